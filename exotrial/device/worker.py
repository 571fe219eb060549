"""The device worker process: the 1 kHz loop, its clock, and the safety it owns.

The session side starts it (multiprocessing, from a forkserver: :mod:`.start`) through
:class:`~.client.DeviceClient`, sends commands over a pipe and reads samples from a
shared-memory :class:`SampleRing`; events come back on the pipe. The loop never waits on the
session side: commands are polled without blocking, samples go to the ring, and in real time a
slow reader loses the oldest samples *and is told*.

Clocks (:mod:`.trial_clock`, the one tick loop's parameter): ``realtime`` sleeps to shortly
before each deadline of a trial and spins the rest, or spins the whole period where the
platform's sleeps overshoot (see :mod:`.clock`; SCHED_FIFO where permitted and safe, gc paused
during a trial), and sleeps between trials; the controller and the safety are given the real
elapsed period, never an assumed 1 ms. ``fast`` runs as fast as possible in simulated time,
deterministic for a seed, with back-pressure on the ring so nothing is lost.

Faults the worker owns: the in-loop safety trips (``safety.py``), the operator stop (torque 0 on
the next tick, latched until reset), the watchdog (no command or heartbeat from the session side
for 0.5 s -> safe stop), and deadline overruns: one period over 20 ms, or more than 50 late
periods (> 1.5 ms) in the last 1000, trip ``DEADLINE``. Shorter stalls (this VM shows 1-6 ms)
are counted and handled with the true elapsed time. The faults tests inject: :mod:`.faults`.
"""

from __future__ import annotations

import contextlib
import gc
import os
import signal
import sys
import time
from dataclasses import dataclass

from ..bus.can_settings import CanSettings
from ..control.controller import Controller
from . import clock, drive_watchdog, host_timing
from . import messages as msg_
from . import safety as sf
from . import trial_clock as tc
from .backend import RigBackend
from .bring_up import bring_up
from .fast_trial import FastTrial, warm
from .messages import Command
from .ring import SampleRing
from .safety import Safety
from .trial import CHANNELS, TrialLoop, TrialSpec
from .unreachable import rig_error
from .worker_config import (  # noqa: F401 - re-exported: the worker's configuration
    CLIENT_TIMEOUT_S,
    DEAD_AFTER_S,
    WATCHDOG_S,
    WorkerConfig,
)

STATUS_EVERY_S = 0.02
GIL_SWITCH_S = 1e-4
IDLE_STATUS_EVERY_S = 0.05  # between trials: the rig's state to the operator window, ~20 Hz


@dataclass
class TrialStop:
    """Why a running trial stops early, as the commands and the subject say (none: runs on)."""

    reason: str = ""
    difficulty: bool = False


class Worker:
    """Runs inside the worker process; see the module docstring."""

    def __init__(self, cfg: WorkerConfig, conn, ring_name: str):
        self.cfg, self.conn = cfg, conn
        self.ring = SampleRing(len(CHANNELS), name=ring_name)
        model = cfg.drive
        self.params = cfg.controller
        # the clock first: from the rig's connect on, the idle loop must follow at once (a
        # CAN drive's heartbeat consumer expires 50 ms after the host goes quiet)
        self.policy, self.spin_s = (clock.choose_clock(self.params.dt) if cfg.clock == "realtime"
                                    else ("fast", 0.0))
        #: the spin of commissioning's timing probe, measured now for the same reason
        self.probe_spin_s = (clock.measure_spin(self.params.dt) if cfg.nobody
                             and cfg.clock != "realtime" else self.spin_s)
        self.limits = cfg.limits
        # the compiled tick loaded (compiled, the first time on a machine) before the rig
        # comes up: no trial compiles, and a CAN drive's heartbeat never waits for it
        d = cfg.design
        self.warm_s = warm(d)
        self.ctl = Controller(model, self.params, self.limits.torque_limit, d)
        self.opened = bring_up(cfg)
        self.rig = self.opened.rig
        self.safety = Safety(self.limits, self.params.dt)
        #: the computer as the loop got it (host_timing): pinned, memory locked, gc frozen
        self.host = (host_timing.pin_and_lock(cfg.realtime_cpu) if cfg.clock == "realtime"
                     else {"cpu": None})
        self.came_up = self.rig.came_up()
        #: a session (not commissioning) on a drive that needs a commissioning record and has
        #: no matching one: every trial is refused with this line
        self.refusal = "" if cfg.nobody else drive_watchdog.commissioning_problem(
            cfg.commissioning, self.came_up, cfg.rig_file, cfg.commissioning_file)
        self.latched: sf.Trip | None = None
        self._calibrating = False
        self.last_heard = time.monotonic()
        self.idle_status: dict = {}
        self._started = time.monotonic()
        self._idle_stalled = False

    def send(self, msg: msg_.Message) -> None:
        with contextlib.suppress(BrokenPipeError, OSError):  # session gone: watchdog handles it
            self.conn.send((msg.event, msg.payload()))

    def serve(self) -> None:
        """Between trials: the idle loop at the bus cycle, commands, the watchdog."""
        self.send(msg_.Ready(
            policy=self.policy, pid=os.getpid(), spin_us=self.spin_s * 1e6,
            kernel_warm_s=self.warm_s, host=self.host, commissioning_refusal=self.refusal,
            commissioning=self.cfg.commissioning if not self.refusal else None,
            bus_load=self.rig.bus_load, error_history=self.rig.error_history,
            heartbeat=(_heartbeat_settings(self.cfg.can, self.came_up.get("watchdog", {}))
                       if self.cfg.can else {}),
            extra=self.came_up))
        dt, last_status = self.params.dt, 0.0
        next_tick = time.perf_counter()
        try:
            while True:
                next_tick += dt
                rest = next_tick - time.perf_counter()
                if rest < -0.1:  # far behind (a trial just ran): restart the schedule
                    next_tick = time.perf_counter()
                if self.conn.poll(max(rest, 0.0)) and not self._commands():
                    break
                self._idle_tick()
                now = time.monotonic()
                if now - last_status > IDLE_STATUS_EVERY_S:
                    last_status = now
                    self.send(msg_.Idle(extra=self.idle_status))
                if now - self.last_heard > self.cfg.watchdog_s:
                    self.rig.disable()
                    if self.latched is None:
                        self.latched = sf.Trip(sf.WATCHDOG, 0.0, {"silent_s": self.cfg.watchdog_s})
                        self.send(msg_.Fault(reason=str(self.latched), code=sf.WATCHDOG))
        finally:
            self.rig.disable()
            with contextlib.suppress(Exception):  # the bus may be gone already
                self.rig.close()
            self.ring.close()

    def _commands(self) -> bool:
        """Handle every waiting command (a trial runs to its end here); False: shut down."""
        while self.conn.poll(0):
            try:
                cmd, arg = self.conn.recv()
            except (EOFError, OSError):
                return False  # session side gone: nothing is running here, stop
            self.last_heard = time.monotonic()
            if cmd == Command.SHUTDOWN:
                return False
            self.handle_idle(cmd, arg)
        return True

    def _idle_tick(self) -> None:
        """One bus cycle with the drive disabled and zero torque (CAN: RPDO, SYNC, heartbeat,
        the drive's answer), so the drive's heartbeat consumer never expires between trials; a
        fault found here latches and reaches the session at once."""
        inj = self.cfg.inject
        if (inj.idle_stall_ms is not None and not self._idle_stalled
                and time.monotonic() - self._started > inj.idle_stall_after_s):
            self._idle_stalled = True  # injected, once: the loop freezes
            time.sleep(inj.idle_stall_ms / 1000.0)
        self.idle_status = self.rig.idle()
        fault = self.rig.fault
        if fault and self.latched is None:
            self.latched = sf.Trip(sf.RIG, 0.0, detail=fault)
            self.send(msg_.Fault(reason=f"rig fault between trials: {fault}", code=sf.RIG,
                                 idle=True))

    def handle_idle(self, cmd: Command, arg) -> None:
        if cmd == Command.HEARTBEAT:
            self.send(msg_.Heartbeat(t=time.monotonic()))
        elif cmd == Command.START_TRIAL:
            if self.refusal:
                self.send(msg_.Refused(reason=self.refusal))
            elif self.latched is not None:
                self.send(msg_.Refused(reason=f"latched fault: {self.latched}; reset first"))
            else:
                self.run_trial(TrialSpec(**arg))
        elif cmd == Command.RESET:
            self.rig.reset_fault()
            self.latched = None
            self.safety.reset()
            self.ctl.reset(0.0)
            self.send(msg_.ResetDone(fault=self.rig.fault or ""))
        elif cmd == Command.OPERATOR_STOP:
            self.rig.disable()
            self.latched = sf.Trip(sf.OPERATOR, 0.0)
            self.send(msg_.Fault(reason="operator stop", code=sf.OPERATOR))
        elif cmd == Command.CALIBRATING:
            self._calibrating = bool(arg)
        elif cmd == Command.HOST_LOSS:
            self.send(msg_.HostLoss(extra=self._host_loss()))
            self.last_heard = time.monotonic()  # the session's heartbeats waited meanwhile
        elif cmd == Command.HOST_PROBE:
            self.send(msg_.HostProbe(extra=self._host_probe(float(arg))))
            self.last_heard = time.monotonic()

    def _host_loss(self) -> dict:
        """Commissioning, nobody on the rig: the host withheld from the enabled drive
        (drive_watchdog.host_loss); a latched fault or a session's worker refuses it."""
        if not self.cfg.nobody:
            return {"ok": False, "not_run": "only from `exotrial-rig check`"}
        if self.latched is not None:  # the drive is not enabled: nothing to withhold it from
            return {"ok": False, "not_run": f"a fault is latched ({self.latched})"}
        return self.rig.host_loss()

    def _host_probe(self, seconds: float) -> dict:
        """The platform's 1 kHz timing on the real-time schedule, the rig kept alive
        (commissioning only: the session's heartbeats are not read meanwhile)."""
        if not self.cfg.nobody:
            return {"ok": False, "why": "only from `exotrial-rig check`"}
        policy, spin = ((self.policy, self.spin_s) if self.cfg.clock == "realtime"
                        else clock.choose_clock(self.params.dt, self.probe_spin_s))
        out = host_timing.probe(seconds, self.params.dt, spin, self.rig.idle, clock.wait_until)
        out.update(policy=policy, spin_us=spin * 1e6, **self.host)
        if self.rig.fault is not None:  # a rig that faulted meanwhile was not kept alive
            out.update(ok=False, rig_fault=self.rig.fault)
        if "SCHED_FIFO" not in policy and "throttled" not in policy:
            out["grant"] = host_timing.GRANT_FIFO
        return out

    def run_trial(self, spec: TrialSpec) -> None:
        """One trial: the tick loop on the clock that fits it, then how it ended."""
        self.safety.reset()
        self.rig.reset_sensor_stats()  # a CAN rig's sensors: counted for this trial
        loop = TrialLoop(spec, self.rig, self.ctl, self.safety, self.params.dt)
        clk = self._clock(loop)
        started = clk.started_at if isinstance(clk, tc.RealTime) else time.perf_counter()
        self.send(msg_.TrialStarted(n=loop.n, clock_at_start=started))
        stop = self._ticks(loop, clk)
        self._end_trial(loop, clk, stop)

    def _clock(self, loop: TrialLoop) -> tc.TickClock:
        """Real time; or simulated time, compiled on the simulated rig itself, else the real
        rig's Python tick."""
        cfg, dt = self.cfg, self.params.dt
        if cfg.clock == "realtime":
            return tc.RealTime(self.ring, dt, self.spin_s, cfg.max_period_s,
                               cfg.max_late_per_1000, cfg.inject, drive=self.opened.drive)
        fast = FastTrial.attach(loop) if cfg.compiled else None
        if fast is not None:
            return tc.Compiled(self.ring, dt, fast, calibrating=self._calibrating, pace=cfg.pace)
        return tc.Simulated(self.ring, dt, pace=cfg.pace)

    def _ticks(self, loop: TrialLoop, clk: tc.TickClock) -> TrialStop:
        """The one tick loop: ``clk`` advances the trial; where it says, the commands, the
        subject's report, the status and the watchdog are looked at. Ends at zero torque."""
        stop, last_status = TrialStop(), time.perf_counter()
        gc.disable()
        try:
            while not loop.done:
                clk.advance(loop)
                stop.reason = stop.reason or clk.stop_reason
                if loop.safety.tripped:
                    break
                if not clk.look_now(loop):
                    continue
                self._look(loop, stop)
                if stop.reason or stop.difficulty or self.latched:
                    break
                if (now := time.perf_counter()) - last_status > STATUS_EVERY_S:
                    last_status = now
                    self.send(msg_.Status(t=loop.t, I_c=loop.I_c, flags=loop.safety.flags))
                if time.monotonic() - self.last_heard > self.cfg.watchdog_s:
                    loop.safety.trip(sf.WATCHDOG, loop.t, silent_s=self.cfg.watchdog_s)
            if not loop.done:  # stopped early: one more tick commands (and records) zero
                clk.finish(loop)
        finally:
            self.rig.disable()  # zero torque, whatever happened
            gc.enable()
            if isinstance(clk, tc.Simulated):
                clk.flush()
        return stop

    def _look(self, loop: TrialLoop, stop: TrialStop) -> None:
        """Mid-trial: the simulated subject's report, then every waiting command."""
        if self._calibrating and self.rig.difficulty:  # the simulated subject's report
            stop.difficulty = True
        while self.conn.poll(0):
            try:
                cmd, _arg = self.conn.recv()
            except (EOFError, OSError):
                loop.safety.trip(sf.WATCHDOG, loop.t, pipe_closed=1.0)
                stop.reason = "session side gone"
                return
            self.last_heard = time.monotonic()
            if cmd == Command.OPERATOR_STOP:
                loop.safety.trip(sf.OPERATOR, loop.t)
                self.rig.disable()
                self.latched = sf.Trip(sf.OPERATOR, loop.t)
            elif cmd == Command.ABORT:
                stop.reason = "aborted by the operator"
            elif cmd == Command.DIFFICULTY:
                stop.difficulty = True

    def _end_trial(self, loop: TrialLoop, clk: tc.TickClock, stop: TrialStop) -> None:
        trip = loop.safety.tripped
        if trip is not None and trip.code != sf.OPERATOR:
            self.latched = trip
        self._calibrating = False
        self.send(trial_ended(loop, self.rig, clk.timing.stats(clk.periods, self.params.dt),
                              stop.reason, stop.difficulty))


def trial_ended(loop: TrialLoop, rig: RigBackend, timing: dict, stop_reason: str,
                difficulty: bool) -> msg_.TrialEnded:
    """How a trial ended, as the session side reads it (the worker's and the in-process
    device's one message): its ticks, why it stopped, its trip, events and timing."""
    trip = loop.safety.tripped
    return msg_.TrialEnded(
        n=loop.k, done=loop.done, stop_reason=stop_reason, difficulty=difficulty,
        t_end=loop.t, fault=str(trip) if trip else "", fault_code=trip.code if trip else 0,
        events=list(loop.events), fresh=dict(loop.fresh), sensors=rig.sensor_summary(),
        timing=timing)


def _heartbeat_settings(can: CanSettings, watchdog: dict) -> dict:
    """The heartbeats both ways as configured (and read back at connect); for a drive on
    node guarding (drive_watchdog) its guard time and life time instead."""
    if watchdog.get("detection") == drive_watchdog.LIFE_GUARDING:
        return {"guard_time_ms": watchdog["configured"]["0x100C:00"],
                "life_time_ms": watchdog["timeout_ms"]}
    return {"drive_producer_ms": can.drive_heartbeat_ms,
            "drive_consumer_of_host_ms": can.host_heartbeat_timeout_ms}


def worker_main(cfg: WorkerConfig, conn, ring_name: str) -> None:
    """Entry point of the worker process."""
    # The loop shares the GIL with other threads (canopen's receive thread during the CAN
    # start-up, the simulated drive's heartbeat clock in can_sim). At Python's default 5 ms
    # switch interval a thread waiting for the GIL while the loop spins waits up to 5 ms (a
    # SYNC's answer arrived late and periods overran); 100 µs hands it over within a tenth of
    # a period.
    if cfg.clock == "realtime":
        sys.setswitchinterval(GIL_SWITCH_S)
    # Ctrl-C in the terminal reaches the whole process group: the session side decides what
    # happens (it aborts the trial and shuts the worker down); the worker never dies of it
    # mid-tick with torque on
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        worker = Worker(cfg, conn, ring_name)
    except Exception as e:  # the rig never came up: one line for the operator, then exit
        with contextlib.suppress(BrokenPipeError, OSError):
            failed = msg_.Failed(reason=rig_error(cfg.rig_file, cfg.can, e))
            conn.send((failed.event, failed.payload()))
        return
    worker.serve()
    # served to the end: drive disabled, bus and ring closed. Skip the interpreter's teardown
    # (~0.2 s of module finalisation, numba's and LLVM's included) the session waits for
    for stream in (sys.stdout, sys.stderr):
        with contextlib.suppress(Exception):
            stream.flush()
    os._exit(0)
