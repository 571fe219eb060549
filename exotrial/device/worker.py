"""The device worker process: the 1 kHz loop, its clock, and the safety it owns.

The session side starts it (multiprocessing, spawn) through :class:`DeviceClient`, sends
commands over a pipe and reads samples from a shared-memory :class:`SampleRing`; events come back
on the pipe. The loop never waits on the session side: commands are polled without blocking,
samples go to the ring, and in real time a slow reader loses the oldest samples *and is told*.

Clocks: ``realtime`` sleeps to shortly before each deadline of a trial and spins the rest,
or spins the whole period where the platform's sleeps overshoot (see :mod:`.clock`;
SCHED_FIFO where permitted and safe, gc paused during a trial), and sleeps between trials;
the controller and the safety are given the real elapsed period, never an assumed 1 ms.
``fast`` runs as fast as possible in simulated time, deterministic for a seed, with
back-pressure on the ring so nothing is lost.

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
from collections import deque
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, cast

import numpy as np

from ..bus.can_settings import CanSettings
from ..control.controller import Controller
from ..control.design import Design
from ..control.params import ControllerParams, DriveModel
from ..sim import population
from ..sim.truth import PlantTruth
from . import clock, drive_watchdog, host_timing
from . import messages as msg_
from . import safety as sf
from .backend import RigBackend, TwoAxisRig, open_backend
from .clock import LATE_FACTOR, MAX_LATE_PER_1000, MAX_PERIOD_S
from .fast_trial import FastTrial, warm
from .faults import FaultInjection, FaultyRig
from .imu import TwoAxisImu
from .limits import SafetyLimits
from .messages import Command
from .rigfile import ImuSettings
from .ring import SampleRing
from .safety import Safety
from .trial import CHANNELS, TrialLoop, TrialSpec
from .unreachable import rig_error

if TYPE_CHECKING:
    from ..sim.rig import SimRig
    from .can_rig import CanRig

WATCHDOG_S = 0.5  # worker side: session silent this long -> safe stop
CLIENT_TIMEOUT_S = 0.08  # session side: worker silent this long -> the operator is told (<100 ms)
DEAD_AFTER_S = 3.0  # ... and this long -> the trial is given up as lost
STATUS_EVERY_S = 0.02
COMPILED_CHUNK = 1000  # simulated time, compiled: ticks between looks at the pipe (~1 ms wall)
GIL_SWITCH_S = 1e-4
IDLE_STATUS_EVERY_S = 0.05  # between trials: the rig's state to the operator window, ~20 Hz


@dataclass
class WorkerConfig:
    drive: DriveModel  # the controller's model
    controller: ControllerParams
    limits: SafetyLimits
    seed: int = 1
    clock: str = "fast"  # "fast" | "realtime"
    backend: str = "sim"
    can: CanSettings | None = None  # backend can / can_sim
    truth: PlantTruth | None = None  # the simulated plant; None: the model itself
    rig_file: str = ""  # named in the message when the rig cannot be brought up
    nobody: bool = False  # commissioning: nobody on the rig (simulated: no subject, brace open)
    imu: ImuSettings | None = None  # angular (the default) or two_axis_linear
    sensors: dict | None = None  # the rig file's sensor sources (CAN rigs: device/sensors)
    watchdog_s: float = WATCHDOG_S
    max_period_s: float = MAX_PERIOD_S  # one period longer than this trips DEADLINE
    max_late_per_1000: int = MAX_LATE_PER_1000
    #: fault injection for tests (a dict of its fields is taken too: an unknown one is an error)
    inject: FaultInjection = field(default_factory=FaultInjection)
    #: in simulated time on the simulated rig, the compiled loop of whole trials (False: the
    #: real rig's loop, a Python tick calling the same compiled steps; tests compare the two)
    compiled: bool = True
    #: the controller's Design (control/design.py) as made by the session side (DeviceClient
    #: makes it when the config has none); None: the worker designs it (importing
    #: scipy.signal, ~0.8 s)
    design: Design | None = None
    #: the simulated population's spread of personal factors (sim/population.draw); 1: as
    #: calibrated against the paper
    spread: float = 1.0
    #: the commissioning record the rig file names (can.commissioned), its content; a
    #: session on a drive without 0x6007 starts only with a matching one (drive_watchdog)
    commissioning: dict | None = None
    commissioning_file: str = ""
    realtime_cpu: int | None = None  # rig file realtime.cpu: pin the worker, lock its memory
    #: simulated time paced to at most this many times real time (0: as fast as it goes): a
    #: dry run an operator can follow and press STOP in (exotrial-gui --pace)
    pace: float = 0.0

    def __setattr__(self, name: str, value) -> None:
        """A record given as a dict (a test's, a bench's; at construction or later) becomes
        the record, validated: an unknown field is an error here, not a setting the worker
        silently ignores."""
        record = _RECORDS.get(name)
        if record is not None and isinstance(value, dict):
            value = record(**value)
        object.__setattr__(self, name, value)


_RECORDS: dict[str, type] = {"drive": DriveModel, "controller": ControllerParams,
                             "can": CanSettings, "truth": PlantTruth, "imu": ImuSettings,
                             "limits": SafetyLimits, "design": Design, "inject": FaultInjection}


@dataclass
class TrialTiming:
    periods: deque = field(default_factory=lambda: deque(maxlen=1000))
    late: int = 0
    #: periods skipped after a stall (clock.next_deadline): never run late, back to back
    skipped: int = 0
    compute: list = field(default_factory=list)
    #: can_sim: each tick's compute less the simulated drive's own work, which ran in this
    #: thread (the in-process link) and on a real rig runs on the drive's processor
    host: list = field(default_factory=list)

    def stats(self, all_periods: list[float], dt: float) -> dict:
        p = np.array(all_periods) if all_periods else np.array([dt])
        out = {"period_median_s": float(np.median(p)), "period_p99_s": float(np.percentile(p, 99)),
               "period_max_s": float(p.max()),
               "missed_deadlines": int(np.count_nonzero(p > LATE_FACTOR * dt)),
               "skipped_periods": self.skipped}
        for name, values in (("compute", self.compute), ("host_compute", self.host)):
            c = np.array(values) if values else np.array([0.0])
            out.update({f"{name}_median_s": float(np.median(c)),
                        f"{name}_p99_s": float(np.percentile(c, 99)),
                        f"{name}_max_s": float(c.max())})
        return out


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
        truth = cfg.truth or PlantTruth.from_model(model)
        subject = None if cfg.nobody else population.draw(cfg.seed, cfg.spread)
        two_axis = cfg.imu is not None and cfg.imu.mode == "two_axis_linear"
        self.rig: RigBackend
        self.rig, self._drive_sim = open_backend(cfg.backend, truth, subject,
                                                 self.params, cfg.seed, cfg.can,
                                                 realtime=cfg.clock == "realtime",
                                                 two_axis_imu=two_axis, sensors=cfg.sensors,
                                                 imu_rate_hz=model.imu_rate_hz)
        inj = cfg.inject
        if inj.sensor_drop:  # a sensor delivers nothing new from a trial time on
            self._drop_sensor(inj.sensor_drop, inj.sensor_drop_at_s)
        if inj.drive_errors and self._drive_sim is not None:
            for code in inj.drive_errors:  # the history a serviced drive may have
                self._drive_sim.log_error(code)
            can_rig = cast("CanRig", self.rig)  # a simulated drive: the CAN rig talks to it
            can_rig.error_history = can_rig._error_history()  # as if read at this connect
        if inj.sensor_drift:  # a sensor's zero drifts from a trial time on
            world = (self._drive_sim.rig if self._drive_sim is not None
                     else cast("SimRig", self.rig))
            world.inject_drift(inj.sensor_drift, inj.sensor_drift_at_s, inj.sensor_drift_rate)
        if two_axis:  # the loop sees angular acceleration, converted from the two axes
            assert isinstance(self.rig, TwoAxisRig), "a two-axis IMU needs imu_linear()"
            assert cfg.imu is not None and cfg.imu.radius_m is not None  # the rig file says
            self.rig = TwoAxisImu(self.rig, cfg.imu.radius_m, cfg.imu.mount_deg)
        if inj.sensor_fault:
            self.rig = FaultyRig(self.rig, inj.sensor_fault, inj.sensor_at_s)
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

    def _drop_sensor(self, sensor: str, at_s: float) -> None:
        if self._drive_sim is not None:  # can_sim: the simulated drive stops sending it
            kind = self.cfg.inject.sensor_drop_kind  # "stop", "freeze", "delay:N"
            self._drive_sim.sensor_faults[sensor] = (kind, at_s)
        else:
            setattr(self.rig, f"drop_{sensor}_at", at_s)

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
            heartbeat=(_heartbeat_settings(self.cfg.can, getattr(self.rig, "watchdog", {}))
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
        self.safety.reset()
        self.rig.reset_sensor_stats()  # a CAN rig's sensors: counted for this trial
        loop = TrialLoop(spec, self.rig, self.ctl, self.safety, self.params.dt)
        self.send(msg_.TrialStarted(n=loop.n))
        realtime = self.cfg.clock == "realtime"
        dt = self.params.dt
        timing, periods = TrialTiming(), []
        drive = self._drive_sim  # can_sim's simulated drive (None on other backends)
        stop_reason, difficulty = "", False
        fast = None if realtime or not self.cfg.compiled else FastTrial.attach(loop)
        if fast is not None:  # simulated time on the simulated rig: the compiled loop
            self._end_trial(loop, timing, [], *self._run_compiled(loop, fast))
            return
        gc.disable()
        pending: list = []  # simulated time: rows go to the ring in blocks
        try:
            t_prev = time.perf_counter()
            deadline = t_prev + dt
            last_status = t_prev
            while not loop.done:
                if realtime:
                    clock.wait_until(deadline, self.spin_s)
                    now = time.perf_counter()
                    period = now - t_prev
                    t_prev = now
                    deadline, skipped = clock.next_deadline(deadline, now, dt)
                    timing.skipped += skipped
                    drive_before = drive.busy_s if drive is not None else 0.0
                    row = loop.tick(period)
                    timing.compute.append(time.perf_counter() - now)
                    if drive is not None:
                        timing.host.append(timing.compute[-1] - drive.busy_s + drive_before)
                    self._maybe_stall(loop)
                    self.ring.put(row)
                    self._deadline_check(loop, timing, period, dt)
                else:
                    now, period = time.perf_counter(), dt
                    pending.append(loop.tick(dt))
                    if self.cfg.pace and loop.k % 20 == 0:
                        clock.pace(t_prev, loop.k * dt, self.cfg.pace)
                    if len(pending) >= 250 or loop.done:
                        if not self.ring.put_many(pending):
                            stop_reason = "sample ring full for 5 s: session side not reading"
                        pending = []
                periods.append(period)
                if loop.safety.tripped:
                    break
                if realtime or loop.k % 50 == 0:  # simulated time: look around every 50 ticks
                    stop_reason, difficulty = self._poll(loop, stop_reason, difficulty)
                    if stop_reason or difficulty or self.latched:
                        break
                    if now - last_status > STATUS_EVERY_S:
                        last_status = now
                        self.send(msg_.Status(t=loop.t, I_c=loop.I_c, flags=loop.safety.flags))
                    if time.monotonic() - self.last_heard > self.cfg.watchdog_s:
                        loop.safety.trip(sf.WATCHDOG, loop.t, silent_s=self.cfg.watchdog_s)
            if not loop.done:  # stopped early: one more tick commands (and records) zero
                loop.safety.hold_zero = True
                pending.append(loop.tick(dt))
        finally:
            self.rig.disable()  # zero torque, whatever happened
            gc.enable()
            self.ring.put_many(pending)
        self._end_trial(loop, timing, periods, stop_reason, difficulty)

    def _run_compiled(self, loop: TrialLoop, fast: FastTrial) -> tuple[str, bool]:
        """A simulated-time trial in compiled chunks of COMPILED_CHUNK ticks. Between chunks,
        as the plain loop does every 50 ticks: commands, the watchdog, the status; the
        subject's difficulty report stops the chunk at the same tick the plain loop would.
        The compiled run advances the objects' own arrays: a command changes what the next
        chunk runs with."""
        stop_reason, difficulty = "", False
        last_status = start = time.perf_counter()
        pace = self.cfg.pace
        # paced: chunks of 20 ms of wall time, so a command is seen within one
        chunk = max(1, round(0.02 * pace / self.params.dt)) if pace else COMPILED_CHUNK
        try:
            while fast.k < loop.n:
                rows = fast.run(min(loop.n, fast.k + chunk),
                                stop_every=50 if self._calibrating else 0)
                if pace:
                    clock.pace(start, fast.k * self.params.dt, pace)
                if not self.ring.put_many(rows):
                    stop_reason = "sample ring full for 5 s: session side not reading"
                if fast.tripped:
                    break
                silent = time.monotonic() - self.last_heard > self.cfg.watchdog_s
                if (self.conn.poll(0) or silent or stop_reason
                        or (self._calibrating and fast.difficulty)):
                    stop_reason, difficulty = self._poll(loop, stop_reason, difficulty)
                    if silent:
                        loop.safety.trip(sf.WATCHDOG, loop.t, silent_s=self.cfg.watchdog_s)
                    if stop_reason or difficulty or self.latched or fast.tripped:
                        break
                now = time.perf_counter()
                if now - last_status > STATUS_EVERY_S:
                    last_status = now
                    self.send(msg_.Status(t=loop.t, I_c=loop.I_c, flags=loop.safety.flags))
            if fast.k < loop.n:  # stopped early: one more tick commands (and records) zero
                loop.safety.hold_zero = True  # the same state the compiled run reads
                self.ring.put_many(fast.run(fast.k + 1))
        finally:
            self.rig.disable()  # zero torque, whatever happened
        return stop_reason, difficulty

    def _maybe_stall(self, loop) -> None:
        inj = self.cfg.inject
        if inj.stall_at_s is not None and abs(loop.t - inj.stall_at_s) < 0.0005:
            time.sleep(inj.stall_ms / 1000.0)  # injected: the process is late this tick

    def _deadline_check(self, loop, timing: TrialTiming, period: float, dt: float) -> None:
        late = period > LATE_FACTOR * dt
        if len(timing.periods) == timing.periods.maxlen and timing.periods[0] > LATE_FACTOR * dt:
            timing.late -= 1
        timing.periods.append(period)
        timing.late += late
        if period > self.cfg.max_period_s or timing.late > self.cfg.max_late_per_1000:
            loop.safety.trip(sf.DEADLINE, loop.t, period_s=period, late_in_1000=timing.late)

    def _poll(self, loop, stop_reason: str, difficulty: bool) -> tuple[str, bool]:
        if self._calibrating and self.rig.difficulty:  # the simulated subject's report
            difficulty = True
        while self.conn.poll(0):
            try:
                cmd, arg = self.conn.recv()
            except (EOFError, OSError):
                loop.safety.trip(sf.WATCHDOG, loop.t, pipe_closed=1.0)
                return "session side gone", difficulty
            self.last_heard = time.monotonic()
            if cmd == Command.OPERATOR_STOP:
                loop.safety.trip(sf.OPERATOR, loop.t)
                self.rig.disable()
                self.latched = sf.Trip(sf.OPERATOR, loop.t)
            elif cmd == Command.SET_IC:
                loop.I_c = float(arg)
                loop.events.append((loop.k, "I_c", loop.I_c))
            elif cmd == Command.ABORT:
                stop_reason = "aborted by the operator"
            elif cmd == Command.DIFFICULTY:
                difficulty = True
        return stop_reason, difficulty

    def _end_trial(self, loop, timing, periods, stop_reason, difficulty) -> None:
        trip = loop.safety.tripped
        if trip is not None and trip.code != sf.OPERATOR:
            self.latched = trip
        self._calibrating = False
        self.send(trial_ended(loop, self.rig, timing.stats(periods, self.params.dt),
                              stop_reason, difficulty))


def trial_ended(loop: TrialLoop, rig: RigBackend, timing: dict, stop_reason: str,
                difficulty: bool) -> msg_.TrialEnded:
    """How a trial ended, as the session side reads it (the worker's and the in-process
    device's one message): its ticks, why it stopped, its trip, events and timing."""
    trip = loop.safety.tripped
    return msg_.TrialEnded(
        n=loop.k, done=loop.done, stop_reason=stop_reason, difficulty=difficulty,
        t_end=loop.t, fault=str(trip) if trip else "", fault_code=trip.code if trip else 0,
        events=loop.events, fresh=dict(loop.fresh), sensors=rig.sensor_summary(),
        extra=timing)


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
