"""Worker timing: a real-time trial on the sim backend beside the platform's own tail.

Prints the worker's period error (median / p99 / p99.9 / max, periods over 1.5 ms), the same
for a plain C clock_nanosleep 1 kHz loop run right after (the platform; compiled with gcc),
stream latency (sample produced -> readable on the session side) and operator-stop latency
(command sent -> zero torque commanded); then the same trial over can_sim (the CAN code against
the simulated drive on a virtual bus): period error and compute per tick, which includes the
wait for the SYNC's answer. Targets (issue 4): period error p99 <= 100 us; worker p99.9 <= 2x
the platform's; stream latency p99 <= 2 ms; stop latency p99 <= 2 ms; (issue 12) can_sim
compute p99 <= 300 us; (issue 16) the first real-time trial starts <= 2 s after the worker
does, and the compiled controller's period error p99 is no worse than the plain one's (today's
before issue 16), both measured here, same run. (issue 27) The sensor step, for each of the rig
files' sensor forms: the host's share of one tick for its sensors (the SYNC's bookkeeping,
the compiled step of the torque frame or PDO of every SYNC and of the IMU's frames when due;
a serial IMU's reader thread commits by itself: what it takes from the tick is in the figure),
in the loop at the worker's 1 kHz clock, p99 <= 20 us, beside cantools' own per-frame decode.
(issue 43) With LSL outlets pushing the rows and the simulated EMG amplifier's stream recorded
by an inlet (the session side's work, and a third process on the two cores), the same period
error and compute figures as without.
Run: python bench/worker.py [seconds, default 30]  |  python bench/worker.py --sensors  |
python bench/worker.py --lsl [seconds] (LSL only; LSLAPICFG=tests/lsl_api.cfg is set if unset)
"""

from __future__ import annotations

import os
import subprocess
import sys
import tempfile
import threading
import time
from dataclasses import asdict
from pathlib import Path

import numpy as np

from exotrial.control.params import ControllerParams, DriveModel
from exotrial.device.client import DeviceClient
from exotrial.device.safety import SafetyLimits
from exotrial.device.trial import CH, TrialSpec
from exotrial.device.worker import WorkerConfig

C_LOOP = r"""
#include <stdio.h>
#include <stdlib.h>
#include <time.h>
int main(int argc, char **argv) {
  int n = atoi(argv[1]); struct timespec next, now, prev; clock_gettime(CLOCK_MONOTONIC, &next);
  prev = next;
  for (int i = 0; i < n; i++) {
    next.tv_nsec += 1000000;
    if (next.tv_nsec >= 1000000000) { next.tv_nsec -= 1000000000; next.tv_sec++; }
    clock_nanosleep(CLOCK_MONOTONIC, TIMER_ABSTIME, &next, NULL);
    clock_gettime(CLOCK_MONOTONIC, &now);
    printf("%ld\n", (now.tv_sec - prev.tv_sec) * 1000000000L + (now.tv_nsec - prev.tv_nsec));
    prev = now;
  }
  return 0;
}
"""


def describe(name: str, periods_s: np.ndarray) -> float:
    err = np.abs(periods_s - 1e-3) * 1e6
    q = np.percentile(err, [50, 99, 99.9])
    print(f"{name:<28} period error median {q[0]:7.1f} us  p99 {q[1]:7.1f} us  p99.9 "
          f"{q[2]:8.1f} us  max {err.max():8.1f} us  periods > 1.5 ms: "
          f"{np.count_nonzero(periods_s > 1.5e-3)}")
    return float(q[2])


def platform(seconds: float) -> np.ndarray:
    with tempfile.TemporaryDirectory() as d:
        src, exe = Path(d) / "loop.c", Path(d) / "loop"
        src.write_text(C_LOOP)
        subprocess.run(["gcc", "-O2", "-o", str(exe), str(src)], check=True)
        out = subprocess.run([str(exe), str(int(seconds * 1000))], capture_output=True, text=True,
                             check=True).stdout
    return np.array(out.split(), dtype=float) / 1e9


def can_sim(spec: TrialSpec, lim: dict) -> None:
    c = DeviceClient(WorkerConfig(DriveModel().model_dump(), ControllerParams().model_dump(),
                                  lim, 1, "realtime", "can_sim",
                                  can={"interface": "virtual", "channel": "bench"}))
    load = c.ready_info["bus_load"]
    # the simulated drive runs in the loop's thread (exotrial/sim/can_link.py): 'compute per
    # tick' includes its work (the simulated world, the drive's CANopen side), which on a real
    # rig runs on the drive; the second row leaves it out: the host's own CAN and loop work
    try:
        data, info = c.run_trial(spec)
    finally:
        c.close()
    describe("worker over can_sim", data[1:, CH["period"]])
    for key, what in (("compute", "compute per tick"),
                      ("host_compute", "  less the simulated drive's")):
        timing = info.timing
        print(f"{'':<28} {what:<28} median {timing[key + '_median_s'] * 1e6:4.0f} us  p99 "
              f"{timing[key + '_p99_s'] * 1e6:4.0f} us  max {timing[key + '_max_s'] * 1e6:5.0f} us")
    print(f"{'':<28} (target: compute p99 <= 300 us); policy: {c.policy}; fault: "
          f"{info.fault or 'none'}; bus load estimate {load['share']:.0%} "
          f"({load['frames_per_s']:.0f} frames/s)")


def first_trial(lim: dict) -> float:
    """Seconds from starting a worker to its first real-time trial's first sample."""
    t0 = time.perf_counter()
    first = []
    c = DeviceClient(WorkerConfig(DriveModel().model_dump(), ControllerParams().model_dump(),
                                  lim, 1, "realtime"))
    try:
        c.run_trial(TrialSpec(0.2, True, True, ((0.0, -0.12),), 2.2, 1.0),
                    on_samples=lambda rows: first or first.append(time.perf_counter()))
    finally:
        c.close()
    return first[0] - t0


def startup_and_plain(seconds: float, lim: dict) -> None:
    """Issue 16: the worker's start to its first trial, and two real-time trials (one source:
    the controller is compiled on every path, so the runs measure the VM's spread)."""
    for n in (1, 2):
        s = first_trial(lim)
        print(f"worker start -> first real-time sample, worker {n}: {s:.2f} s (target <= 2 s; "
              f"the first also starts the forkserver)")
    spec = TrialSpec(seconds, True, True, ((0.0, -0.12),), 2.2, 1.0)
    # twice: this VM's noise (a stolen vCPU) moves p99 by 100 us run to run
    for run in (1, 2):
        c = DeviceClient(WorkerConfig(DriveModel().model_dump(), ControllerParams().model_dump(),
                                      lim, 1, "realtime"))
        try:
            data, _ = c.run_trial(spec)
        finally:
            c.close()
        describe(f"worker, real time, run {run}", data[1:, CH["period"]])


def with_lsl(seconds: float, lim: dict) -> None:
    """Issue 43: a real-time trial while the session side pushes its rows to LSL outlets and
    records the simulated amplifier's EMG through an inlet, beside the same trial without."""
    import subprocess as sp

    os.environ.setdefault("LSLAPICFG", str(Path(__file__).resolve().parents[1] / "tests" /
                                           "lsl_api.cfg"))
    from exotrial.device.lsl_settings import StreamEntry
    from exotrial.lsl.inlets import StreamInlet, TrialRecording, find
    from exotrial.lsl.outlets import SessionOutlets

    spec = TrialSpec(seconds, True, True, ((0.0, -0.12),), 2.2, 1.0)
    outlets = SessionOutlets("bench", "bench", channels=True, truth=True)
    amp = sp.Popen([sys.executable, "-m", "exotrial.lsl.sim_emg", "--truth",
                    outlets.ids["truth"], "--parent", str(os.getpid())])
    entry = StreamEntry(type="EMG", name="exotrial-sim-emg", channels=2)
    inlet = StreamInlet(entry, find(entry, 20.0))
    for label, lsl in (("worker, real time, no LSL", False), ("worker, LSL out + EMG in", True)):
        c = DeviceClient(WorkerConfig(DriveModel().model_dump(), ControllerParams().model_dump(),
                                      lim, 1, "realtime"))
        rec = TrialRecording([inlet], stall_s=2.0) if lsl else None
        started: list[float] = []

        def on_event(msg, started=started, lsl=lsl):
            if getattr(msg, "clock_at_start", None) is not None and lsl:
                started.append(msg.clock_at_start + 1e-3)
                outlets.trial_started(started[0])

        try:
            if rec is not None:
                rec.start()
            cpu0 = time.process_time()
            data, info = c.run_trial(spec, on_samples=outlets.push if lsl else None,
                                     on_event=on_event)
            cpu = time.process_time() - cpu0
        finally:
            c.close()
        describe(label, data[1:, CH["period"]])
        t = info.timing
        print(f"{'':<28} compute per tick median {t['compute_median_s'] * 1e6:4.0f} us  p99 "
              f"{t['compute_p99_s'] * 1e6:4.0f} us  max {t['compute_max_s'] * 1e6:5.0f} us;  "
              f"session-side CPU {100 * cpu / seconds:.1f} % of a core")
        if rec is not None:
            (r,) = rec.finish(started[0] if started else 0.0, float(data[-1, CH["t"]]))
            outlets.trial_ended()
            print(f"{'':<28} EMG recorded: {len(r.t)} samples over {r.t[-1] - r.t[0]:.2f} s "
                  f"of the trial's {data[-1, CH['t']]:.2f} s; clock offset "
                  f"{r.attrs['clock_offset_s'] * 1e6:.1f} us ± "
                  f"{r.attrs['clock_offset_uncertainty_s'] * 1e6:.1f} us")
    amp.terminate()
    amp.wait(5)


SENSOR_RIGS = ("can-sim", "can-sim-dbc-imu", "can-sim-drive-analog",
               "can-sim-canopen-amplifier", "can-sim-serial-mti")


def _record(name: str, ticks: int, paced: bool = False) -> tuple:
    """One run over can_sim of the rig file's sensors: the hub's calls of every tick, in order
    (the SYNC's bookkeeping, each frame's handler), each call's wall time summed per tick, and
    the plan; ``paced``: at the worker's clock. The simulated drive answers in the loop's
    thread (sim/can_link.py); a serial MTi's reader thread and the simulated MTi's writer take
    the GIL beside it."""
    from exotrial.bus.can_settings import TPDO2
    from exotrial.control.controller import Controller
    from exotrial.device.can_sim import can_sim_rig
    from exotrial.device.rigfile import load_rig
    from exotrial.sim import population

    if paced:  # the worker's clock (SCHED_FIFO where permitted, its spin), chosen at start
        from exotrial.device.clock import choose_clock, wait_until
        spin = choose_clock(1e-3)[1]
    r = load_rig(name)
    Controller(r.drive, ControllerParams())
    can = r.can.model_copy(update={"channel": f"bench-{name}"})
    rig, drive = can_sim_rig(can, r.plant_truth(), population.draw(1), 1e-3, 1,
                             r.imu.mode == "two_axis_linear", r.sensors.sources(),
                             r.drive.imu_rate_hz)
    hub, spent, ops = rig.hub, [0], []
    clock = time.perf_counter_ns
    begin = hub.begin

    def timed_begin(now):
        ops[-1].append(("b",))
        t0 = clock()
        try:
            return begin(now)
        finally:
            spent[0] += clock() - t0

    def timed_frame(key, f):
        def handler(data, now):
            ops[-1].append(("f", key, data))
            t0 = clock()
            try:
                return f(data, now)
            finally:
                spent[0] += clock() - t0
        return handler

    hub.begin = timed_begin  # the rig's calls (a serial feed's thread commits by itself)
    for key, f in hub.handlers.items():  # the rig calls each frame's handler from this dict
        hub.handlers[key] = timed_frame(key, f)
    per_tick = []
    next_t = time.perf_counter()
    for _ in range(ticks):
        spent[0] = 0
        ops.append([])
        rig.idle()
        per_tick.append(spent[0] / 1e3)
        if paced:
            next_t += 1e-3
            wait_until(next_t, spin)
    if paced:
        os.sched_setscheduler(0, os.SCHED_OTHER, os.sched_param(0))
    plan = rig.plan
    pdos = ([(TPDO2[2] + rig.cfg.node_id, plan.tpdo2, "drive TPDO2")] if plan.tpdo2 else [])
    pdos += [(0x180 + nid, n.objects, f"node {nid} TPDO1") for nid, n in plan.nodes.items()]
    drive.shutdown()
    rig.close()
    return plan, pdos, ops[100:], np.array(per_tick[100:])


def _mti_child(master: int, seconds: float) -> int:
    """A simulated MTi in another process (as on a real rig): MTData2 at 200 Hz into a pty."""
    import os

    from exotrial.bus.sensors import xbus
    child = os.fork()
    if child == 0:
        n, next_t = 0, time.perf_counter()
        while n < seconds * 200:
            next_t += 0.005
            os.write(master, xbus.mtdata2(n, (0.1, -9.8, 0.0), (0.0, 0.0, 0.5)))
            n += 1
            time.sleep(max(0.0, next_t - time.perf_counter()))
        os._exit(0)
    return child


def _replay(plan, pdos: list, ops: list, paced: bool = True) -> tuple[np.ndarray, object]:
    """The recorded ticks' calls on a fresh hub at the loop's 1 kHz cadence (sleep, then spin
    the last 300 µs, as the worker's real-time clock), nothing else in the process: the host's
    own cost of the sensor step. A serial IMU is a real port (a pty) fed by an MTi process."""
    import os
    import tty

    import serial

    from exotrial.device.clock import SPIN_S
    from exotrial.device.sensors.hub import SensorHub
    from exotrial.device.sensors.serial_feed import SerialFeed

    hub = SensorHub(plan, 1e-3, pdos)
    child = None
    for sp in plan.serial.values():
        master, slave = os.openpty()
        tty.setraw(slave)
        child = _mti_child(master, len(ops) / 1000 + 0.5)
        feed = SerialFeed(sp, hub, serial.Serial(os.ttyname(slave), sp.baudrate, timeout=0))
        hub.serial.append(feed)
    begin, handlers, clock, perf = hub.begin, hub.handlers, time.perf_counter_ns, time.perf_counter
    costs, next_t = [], time.perf_counter()
    for tick in ops:
        next_t += 1e-3
        t0 = clock()
        for op in tick:
            if op[0] == "f":
                handlers[op[1]](op[2], perf())
            else:
                begin(perf())
        costs.append((clock() - t0) / 1e3)
        if not paced and not hub.serial:  # back to back (a serial feed needs its 200 Hz)
            continue
        time.sleep(max(0.0, next_t - time.perf_counter() - SPIN_S))
        while time.perf_counter() < next_t:
            pass
    for feed in hub.serial:
        feed.close()
    if child:
        os.waitpid(child, 0)
    return np.array(costs[100:]), hub


def _cadence_penalty() -> str:
    """What the 1 kHz cadence costs any code on this machine: a 20-step Python loop, and two
    calls of a compiled function (the sensor step's ``begin``, on a scratch state, as a tick
    makes at least two compiled calls), each timed back to back, then once per period after
    the worker's sleep and spin (caches and branch predictors cooled by the wait: a VM's
    halted vCPU loses more)."""
    from exotrial.device.clock import SPIN_S
    from exotrial.device.sensors import step

    d = {"a": 1}
    scratch_i, scratch_f = np.zeros(len(step.Head) + 8, np.int64), np.zeros(8)

    def python():
        x = 0
        for i in range(20):
            x += d["a"] * i
        return x

    def compiled():
        step.begin(scratch_i, scratch_f, 0.0)
        step.begin(scratch_i, scratch_f, 0.0)

    clock, text = time.perf_counter_ns, []
    for name, work in (("20 lines of Python", python), ("two compiled calls", compiled)):
        out = []
        for paced in (False, True):
            costs, next_t = [], time.perf_counter()
            for _ in range(3000):
                next_t += 1e-3
                t0 = clock()
                work()
                costs.append((clock() - t0) / 1e3)
                if paced:
                    time.sleep(max(0.0, next_t - time.perf_counter() - SPIN_S))
                    while time.perf_counter() < next_t:
                        pass
            out.append(np.percentile(costs[100:], [50, 99]))
        text.append(f"platform: {name} back to back median {out[0][0]:.1f} us p99 "
                    f"{out[0][1]:.1f} us; alone at the 1 kHz cadence median {out[1][0]:.1f} "
                    f"us p99 {out[1][1]:.1f} us ({out[1][0] / out[0][0]:.1f}x)")
    return "\n".join(text)


PACED_NOTE = " (paced: the MTi sends at 200 Hz)"


def sensor_step(ticks: int = 10000) -> None:
    """The host's per-tick sensor work for each of the rig files' sensor forms. Target (issue
    27): p99 <= 20 us in the loop: the hub's calls of each tick (the SYNC's bookkeeping, each
    frame's handler) timed where the rig makes them, over can_sim at the
    worker's 1 kHz clock (its policy and spin), between the tick's own bus work. Beside it:
    the same calls replayed alone on a fresh hub at the cadence (nothing before them in the
    period: the platform's cold-start penalty in full) and back to back."""
    print(_cadence_penalty())
    _record(SENSOR_RIGS[0], 2000, paced=True)  # warm-up (as the worker warms before trials)
    for name in SENSOR_RIGS:
        plan, pdos, ops, in_loop = _record(name, ticks, paced=True)
        replay, hub = _replay(plan, pdos, ops)
        warm = _replay(plan, pdos, ops, paced=False)[0]
        cost = []
        for m in (m.message for m in plan.messages.values()):
            data = m.encode({s.name: 0 for s in m.signals}, strict=False)
            t0 = time.perf_counter_ns()
            for _ in range(2000):
                m.decode(data)
            cost.append((time.perf_counter_ns() - t0) / 2000 / 1e3)
        print(f"sensor step {name:26s} in the loop median {np.median(in_loop):4.1f} us  p99 "
              f"{np.percentile(in_loop, 99):5.1f} us (target p99 <= 20)  max "
              f"{in_loop.max():6.1f} us | alone at the cadence p99 "
              f"{np.percentile(replay, 99):5.1f} us | back to back p99 "
              f"{np.percentile(warm, 99):5.1f} us{PACED_NOTE * bool(plan.serial)} | "
              f"cantools decode per frame "
              f"{max(cost) if cost else 0:.1f} us | samples {hub.samples} rejected "
              f"{dict(hub.rejected) or 'none'}")


def main(seconds: float) -> None:
    lim = asdict(SafetyLimits(energy_budget_J=1e9))  # measure timing, not the subject
    startup_and_plain(seconds, lim)
    c = DeviceClient(WorkerConfig(DriveModel().model_dump(), ControllerParams().model_dump(),
                                  lim, 1, "realtime"))
    print(f"worker scheduling policy: {c.policy}")
    lat = []
    t_start = [None]

    def on_samples(rows):
        now = time.perf_counter()
        if t_start[0] is None:
            t_start[0] = now - rows[-1, CH["t"]]  # align the trial clock to this process
        lat.extend(now - (t_start[0] + rows[:, CH["t"]]))

    spec = TrialSpec(seconds, True, True, ((0.0, -0.12),), 2.2, 1.0)
    data, info = c.run_trial(spec, on_samples=on_samples)
    w99 = describe("worker (Python, 1 kHz)", data[1:, CH["period"]])
    lat = np.array(lat) - np.min(lat)  # offset of the alignment sample removed
    print(f"stream latency (relative)    median {np.median(lat) * 1e3:.2f} ms  p99 "
          f"{np.percentile(lat, 99) * 1e3:.2f} ms  (missed samples: {info.missed_samples})")
    stops = []
    for _ in range(10):
        c.send("reset")
        c.wait_for("reset_done", 5)
        sent = []
        threading.Timer(0.2, lambda s=sent: (s.append(time.perf_counter()),
                                             c.send("operator_stop"))).start()
        d, _ = c.run_trial(TrialSpec(2.0, True, True, ((0.0, -0.1),), 2.2, 1.0))
        stops.append(len(d))  # ticks until the zero-torque row; 200 ticks had passed at 0.2 s
    stop_ms = (np.array(stops) - 200.0)  # each tick is 1 ms
    print(f"operator stop -> zero torque: median {np.median(stop_ms):.1f} ms  max "
          f"{stop_ms.max():.1f} ms (ticks after the command)")
    c.close()
    can_sim(spec, lim)
    with_lsl(seconds, lim)
    sensor_step()
    p99 = describe("platform (C clock_nanosleep)", platform(seconds))
    print(f"worker p99.9 / platform p99.9 = {w99 / max(p99, 1e-9):.2f} (target <= 2)")


if __name__ == "__main__":
    if sys.argv[1:] == ["--sensors"]:
        sensor_step()
    elif sys.argv[1:2] == ["--lsl"]:
        with_lsl(float(sys.argv[2]) if len(sys.argv) > 2 else 30.0,
                 asdict(SafetyLimits(energy_budget_J=1e9)))
    else:
        main(float(sys.argv[1]) if len(sys.argv) > 1 else 30.0)
