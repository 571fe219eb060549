"""Session runner: executes a schedule, trial by trial, with operator actions (no Qt).

The state machine is data (:data:`ALLOWED`): every change goes through :meth:`_set_state`, and an
operator action not allowed in the current state raises :class:`ActionRefused` with the reason.
Events go to subscribers (the CLI's progress line, the GUI, tests).
"""

from __future__ import annotations

import datetime as _dt
import threading
from collections.abc import Callable
from dataclasses import replace

import numpy as np

from ..control.params import ControllerParams
from ..device import messages as msg_
from ..device.client import DeviceClient, TrialRefused, WorkerDied
from ..device.config import safety_limits, worker_config
from ..device.in_process import InProcessDevice, in_process_device
from ..device.messages import Message
from ..device.trial import CH, CHANNELS, TrialSpec
from ..jit.cache import first_run_notice
from ..kernel.schedule import ic_at
from ..protocol import Condition, TrialPlan
from ..storage import StorageError
from ..storage.store import TrialKept
from ..taskmath import time_to_zero_error
from ..trips import Outcome
from .actions import REQUIRED, OperatorActions  # noqa: F401 - REQUIRED re-exported
from .events import RunnerEvent
from .log import QUIET, SessionLog
from .lsl_link import open_lsl
from .model import Session, TrialResult
from .provenance import plan_attrs
from .restore import restore_values
from .states import (  # noqa: F401 - re-exported: the runner's states and actions
    ACTIONS,
    ALLOWED,
    Action,
    ActionRefused,
    State,
)
from .tare import TARE_S, take_tare
from .trial_record import (
    CAME_UP,
    outcome_of,
    rig_status,
    target_warning,
    trial_attrs,
    trial_spec,
    worker_lost,
)

MAX_TRIES = 3  # headless: consecutive faults of one trial before the session stops


class SessionRunner(OperatorActions):
    """Runs a session's schedule through the device worker process, headless or under a GUI.

    ``clock`` is the worker's: "fast" (simulated time, as fast as possible; countdown and rest
    skipped) or "realtime" (1 kHz wall clock; countdown and rest waited out). ``resumed``:
    opened by ``resume_session`` (its log says so even if the interrupted run logged nothing).
    """

    def __init__(self, session: Session, clock: str = "fast", in_process: bool = False,
                 resumed: bool = False):
        self.s = session
        #: the simulated rig in this process (device/in_process.py), not a worker process
        self.in_process = in_process
        self.state = State.READY
        self.next_index = 0
        self.results: list[TrialResult] = []
        self.listeners: list[Callable[[str, dict], None]] = []
        self.Omega_ref: float | None = None
        self.I_c_calibrated: float | None = None
        #: the sensors' zero (torque offset N·m, IMU bias rad/s²), taken before the first
        #: coupled trial and subtracted in the worker from then on
        self.sensor_zero: tuple[float, float] | None = None
        self._stopped = False
        self._cancelled = ""  # cancel(): run_all stops before the next trial
        self._marked = False  # the operator pressed "subject reports difficulty" this trial
        self._trial_notes: list[str] = []
        self._pause_requested = False
        self._running: TrialPlan | None = None
        self._idle_fault = ""  # a rig fault the worker found between trials
        #: a trial that ran but could not be written (disk full): written before anything else
        self._kept: TrialKept | None = None
        self._warned_target = False  # the first block's sprints mostly missed the target
        m = session.store.manifest
        #: the session log (session.log.jsonl): every event, command and fault, as it happens
        self.log = SessionLog(session.store.folder, m.get("operator", ""), m.get("subject", ""),
                              in_memory=session.store.in_memory)
        resumed = resumed or bool(m.get("trials")) or not self.log.empty
        self.log.event("session", {"opened": "resumed" if resumed else "new", "clock": clock,
                                   "protocol": session.protocol.name,
                                   "rig": session.rig.name, "folder": str(session.store.folder)})
        self._state_lock = threading.RLock()
        self._device_lock = threading.Lock()
        self.notes: list[str] = []
        self.notices: list[str] = []  # one-line remarks for the operator (e.g. on resume)
        p = session.protocol.controller
        self.ctl_params = ControllerParams(I_e_d=p.I_e_d_kgm2, cutoff_hz=p.cutoff_hz,
                                           filter_order=p.filter_order)
        self.limits = safety_limits(session.rig, self.ctl_params, p.torque_limit_Nm,
                                    p.angle_min_rad, p.angle_max_rad, p.velocity_limit_rad_s)
        self.clock = clock
        self.worker_config = worker_config(session.rig, self.ctl_params, self.limits,
                                           session.seed, clock,
                                           session.store.manifest.get("rig_file", ""),
                                           spread=session.spread)
        self.device: DeviceClient | InProcessDevice | None = None
        self.poll_s = 0.0005  # session-side read interval (a GUI sets a few ms: fewer wake-ups)
        self.live: list[Callable[[np.ndarray], None]] = []  # sample taps (the GUI's plots)
        #: more attributes for each trial's file, asked for as it is written (a view's own
        #: measurements of the trial, e.g. the GUI's frame timing)
        self.trial_extras: list[Callable[[], dict]] = []
        session.store.write_spilled()  # resumed: a trial a full disk kept out goes in first
        self.restore()
        #: Lab Streaming Layer (lsl/session.py): only when the rig file asks for it
        self.lsl = open_lsl(self)

    def restore(self) -> None:
        """Resume: the values and the next trial from the session's manifest."""
        restore_values(self)

    def open_device(self) -> DeviceClient | InProcessDevice:
        """Start the worker process (once); its fault, if any, is the session's. Serialised:
        a STOP pressed while the worker is still starting (the first trial's first seconds)
        waits for it and goes to that worker, never to a second one started beside it."""
        with self._device_lock:
            return self._open_device()

    def _open_device(self) -> DeviceClient | InProcessDevice:
        if self.device is None:
            notice = first_run_notice()
            if notice:  # the worker will compile its loop: say so before the wait
                self.notices.append(notice)
                self.emit(RunnerEvent.NOTICE, message=notice)
            self.device = (in_process_device(self.worker_config) if self.in_process
                           else DeviceClient(self.worker_config))
            self._record_rig(self.device.ready_info)
            self.device.poll_s = self.poll_s
            self.device.on_idle = self._idle_event
            self.emit(RunnerEvent.DEVICE, backend=self.worker_config.backend, clock=self.clock,
                      policy=self.device.policy)
        return self.device

    def _record_rig(self, info: dict) -> None:
        """The rig as it came up (CAN: the drive's 0x1018 identity, its EDS and the EDS's
        SHA-256, the bus load estimate, the resolved bus configuration, each sensor's source
        and the DBC's path and SHA-256, how it stops on host loss and, for a drive without
        0x6007, the commissioning record that measured it; the loop's computer) goes into
        the manifest: which drive ran this session's trials, and why it was safe to."""
        store = self.s.store
        came_up = {k: info[k] for k in CAME_UP if info.get(k)}
        if came_up and store.manifest.get("rig_came_up") != came_up:
            store.manifest["rig_came_up"] = came_up
            store.save_manifest()

    def close(self) -> None:
        if self.lsl is not None:
            self.lsl.close()
            self.lsl = None
        if self.device is not None:
            self.device.close()
            self.device = None
            self.emit(RunnerEvent.WORKER_CLOSED)

    # ---- events and state ---------------------------------------------------------------
    def emit(self, what: RunnerEvent, **info) -> None:
        if what not in QUIET:  # the log first: a listener that raises loses nothing
            plan = self._running or (self.s.plans[self.next_index]
                                     if self.next_index < len(self.s.plans) else None)
            self.log.event(what, info, plan.seq if plan else None, plan.label if plan else "")
        for fn in self.listeners:
            fn(what, info)

    def _set_state(self, new: State) -> None:
        if new not in ALLOWED[self.state] and new != self.state:
            raise RuntimeError(f"internal: {self.state} -> {new} is not in the table")
        old, self.state = self.state, new
        self.emit(RunnerEvent.STATE, old=old.value, new=new.value)

    # ---- running trials -----------------------------------------------------------------
    def start_next(self) -> TrialResult:
        """Run the next planned trial to its end through the worker, and record it."""
        with self._state_lock:  # an idle fault from the worker's thread cannot slip in between
            self._require("start_next")
            self.s.store.check_free()  # refuse before the subject starts, not after
            plan = self.s.plans[self.next_index]
            self._running = plan
            self._set_state(State.RUNNING)
        self.emit(RunnerEvent.RIG, at="trial start", **rig_status(self.idle_status))
        self.emit(RunnerEvent.TRIAL_STARTED, plan=plan.label, seq=plan.seq)
        result = self._run(plan)
        self._running = None
        self.results.append(result)
        self.next_index = self._after(plan, result)
        self.emit(RunnerEvent.TRIAL_ENDED, plan=plan.label, outcome=result.outcome, t_c=result.t_c,
                  done=self.next_index, total=len(self.s.plans))
        self._check_target_reached(plan)
        if result.fault:
            self._set_state(State.FAULT)
        elif self.next_index >= len(self.s.plans):
            self._set_state(State.DONE)
        else:
            self._set_state(State.READY)
            if self._pause_requested:
                self._pause_requested = False
                self._set_state(State.PAUSED)
        return result

    def _check_target_reached(self, plan: TrialPlan) -> None:
        """At the end of the first sprint block, said once: the target was mostly missed."""
        if self._warned_target:
            return
        warning = target_warning(self.s.plans, self.results, plan, self.next_index,
                                 self.Omega_ref, self.s.protocol.task.target_speed_factor)
        if warning:
            self._warned_target = True
            self.emit(RunnerEvent.WARNING, message=warning)

    def run_all(self) -> list[TrialResult]:
        """Headless: start every trial in turn (resetting after a fault), until done. A trial
        that ends in a fault ``MAX_TRIES`` times in a row stops the session (resumable)."""
        tries: dict[int, int] = {}
        try:
            while self.state is not State.DONE:
                if self._cancelled:
                    raise ActionRefused(f"{self._cancelled}; every finished trial is kept")
                if self.state is State.FAULT:
                    self.reset()
                    if self.state is State.FAULT:
                        raise ActionRefused("the fault would not clear; see the messages above")
                    continue  # the fault was the last trial's: the schedule may be DONE
                plan = self.s.plans[self.next_index]
                result = self.start_next()
                tries[plan.seq] = tries.get(plan.seq, 0) + 1 if result.fault else 0
                if tries[plan.seq] >= MAX_TRIES:
                    raise ActionRefused(f"{plan.label} ended in a fault {MAX_TRIES} times in a "
                                        f"row (last: {result.fault})")
        finally:
            self.close()
        return self.results

    def _spec(self, plan: TrialPlan) -> TrialSpec:
        return trial_spec(plan, self.s.protocol.task.rms_window_s, self.Omega_ref,
                          self.I_c_calibrated)

    def _run(self, plan: TrialPlan) -> TrialResult:
        spec = self._spec(plan)
        dev = self.open_device()
        why = self.lsl.check() if self.lsl is not None else ""
        if why:  # a stream the rig file records is not there, or not as it says
            self.emit(RunnerEvent.REFUSED, action=Action.START_NEXT, reason=why)
            self.emit(RunnerEvent.FAULT, reason=why)
            return TrialResult(plan, Outcome.REFUSED, None, None, why)
        if plan.coupled and self.sensor_zero is None:
            why = self._tare(dev, plan)
            if why:
                self.emit(RunnerEvent.FAULT, reason=why)
                return TrialResult(plan, Outcome.REFUSED, None, None, why)
        if self.sensor_zero is not None:
            spec = replace(spec, tau_offset=self.sensor_zero[0], imu_bias=self.sensor_zero[1])
        calib = plan.condition is Condition.CALIBRATION
        if self.clock == "realtime":
            self._wait(RunnerEvent.COUNTDOWN, self.s.protocol.task.countdown_s, plan)
        received: list[np.ndarray] = []

        def tap(rows: np.ndarray) -> None:
            received.append(rows)
            for fn in self.live:
                fn(rows)
            if self.lsl is not None:
                self.lsl.rows(rows)

        if self.lsl is not None:
            self.lsl.trial_begins(plan.label, plan.seq, plan.catch or "")

        started_at = _dt.datetime.now().astimezone().isoformat(timespec="milliseconds")
        try:
            data, ended = dev.run_trial(spec, tap, self._device_event, calibrating=calib)
        except TrialRefused as e:  # nothing ran (a fault latched, e.g. between trials)
            self.emit(RunnerEvent.REFUSED, action=Action.START_NEXT, reason=str(e))
            self.emit(RunnerEvent.FAULT, reason=str(e))
            return TrialResult(plan, Outcome.REFUSED, None, None, str(e))
        except WorkerDied as e:  # keep what arrived, say what happened
            data = np.concatenate(received) if received else np.empty((0, len(CHANNELS)))
            t_end = float(data[-1, CH["t"]]) if len(data) else 0.0
            ended = worker_lost(len(data), t_end, str(e))
            self.device = None
        return self._record(plan, spec, data, ended, started_at)

    def _record(self, plan: TrialPlan, spec: TrialSpec, data: np.ndarray,
                ended: msg_.TrialEnded, started_at: str) -> TrialResult:
        """Write the trial that ran, set the values it sets, say how it ended."""
        last = ({"theta": float(data[-1, CH["theta"]]), "tau_s": float(data[-1, CH["tau_s"]])}
                if len(data) else {})
        self.emit(RunnerEvent.RIG, at="trial end", **rig_status({
            "samples": len(data), "done": ended.done, "stop_reason": ended.stop_reason,
            "fault": ended.fault, **last}))
        difficulty = plan.condition is Condition.CALIBRATION and ended.difficulty
        result = outcome_of(ended, difficulty)
        fault = ended.fault or ("operator stop" if self._stopped else "")
        t_c = (time_to_zero_error(data[:, CH["t"]], data[:, CH["e_x"]])
               if plan.task == "sprint" and len(data) > 1 else None)
        attrs = {**trial_attrs(plan, spec, data, ended, result=result, fault=fault, t_c=t_c,
                               dt=self.ctl_params.dt, difficulty=difficulty),
                 "started_at": started_at, "clock": self.clock,
                 "policy": getattr(self.device, "policy", ""),
                 "operator_notes": "\n".join(self._trial_notes)}
        self._trial_notes = []
        for extra in self.trial_extras:  # e.g. the GUI's frame timing of this trial
            attrs.update(extra())
        streams = (self.lsl.trial_done(plan.label, str(result), data)
                   if self.lsl is not None else [])
        try:
            path = self.s.store.write_trial(plan_attrs(plan), CHANNELS, data, attrs,
                                            ended.events, streams=streams)
        except TrialKept as e:  # ran, not written: kept (memory, spill file) until it can be
            self._kept = e
            self.emit(RunnerEvent.FAULT, reason=str(e))
            return TrialResult(plan, Outcome.KEPT, t_c, e.spilled, str(e))
        except StorageError as e:  # the trial failed to record: say so, stop, keep the rest
            self.emit(RunnerEvent.FAULT, reason=str(e))
            return TrialResult(plan, Outcome.FAILED, t_c, None, str(e))
        self._values_from(plan, spec, data, result, difficulty)
        if fault:
            self.emit(RunnerEvent.FAULT, reason=fault)
        if self.clock == "realtime" and not fault:
            self._wait(RunnerEvent.REST, self.s.protocol.task.rest_s, plan)
        return TrialResult(plan, result, t_c, path, fault)

    def _values_from(self, plan: TrialPlan, spec: TrialSpec, data: np.ndarray,
                     result: Outcome, difficulty: bool) -> None:
        """The values a recorded trial sets: Ω_ref from the preferred-velocity trial, the
        calibrated I_c from the report of difficulty."""
        if plan.condition is Condition.PREFERRED and result is Outcome.COMPLETE:
            self.set_omega_ref(plan, data)
        if difficulty:
            t = data[-1, CH["t"]]
            who = ("operator: subject reports difficulty" if self._marked
                   else "simulated subject reported difficulty")
            self.set_ic(ic_at(spec.ic_profile, t), plan, t, who)
        self._marked = False

    @property
    def idle_status(self) -> dict:
        """The rig between trials (angle, torque sensor, IMU, drive state, ...), newest first
        come; a view polls it at its own rate (``{}`` before the worker has started)."""
        return self.device.idle_status if self.device is not None else {}

    def _idle_event(self, msg: Message) -> None:
        """From the worker between trials (its event thread): a fault found while idle stops
        the session at once. The ~20 Hz status is kept by the client, not broadcast."""
        if not isinstance(msg, msg_.Fault):
            return
        with self._state_lock:
            self._idle_fault = msg.reason
            if self.state in (State.READY, State.PAUSED):
                self._set_state(State.FAULT)
        self.emit(RunnerEvent.FAULT, **msg.payload())

    def _device_event(self, msg: Message) -> None:
        if isinstance(msg, msg_.TrialStarted) and self.lsl is not None:
            # row k ran one period after the clock's start plus the periods before it
            self.lsl.started(msg.clock_at_start + self.ctl_params.dt)
        if isinstance(msg, msg_.Status | msg_.WorkerSilent | msg_.Fault):
            self.emit(RunnerEvent(msg.event), **msg.payload())  # passed on under its name

    def _wait(self, what: RunnerEvent, seconds: float, plan: TrialPlan) -> None:
        """Countdown before / rest after a trial (real time only), announced each second."""
        import time

        end = time.monotonic() + seconds
        while (left := end - time.monotonic()) > 0:
            self.emit(what, left_s=left, plan=plan.label)
            time.sleep(min(0.1, left))

    def _after(self, plan: TrialPlan, result: TrialResult) -> int:
        """Index of the next trial: calibration ends at the first report of difficulty; a
        trial the worker refused to start never ran, so it is next again."""
        if result.outcome is Outcome.REFUSED or (result.outcome is not Outcome.COMPLETE
                                                 and self.still_required(plan.condition)):
            return plan.seq  # never ran, or later trials need its value: it runs again
        nxt = plan.seq + 1
        if plan.condition is Condition.CALIBRATION:
            rest = [p for p in self.s.plans[nxt:] if p.condition is Condition.CALIBRATION]
            if self.I_c_calibrated is not None:
                nxt += len(rest)
            elif not rest:  # ramp ended without a report: its limit is the value
                last = plan.ic_profile(None)[-1][1]
                self.set_ic(last, plan, plan.duration_s, "ramp limit reached, no report")
        return nxt

    def _tare(self, dev: DeviceClient | InProcessDevice, plan: TrialPlan) -> str:
        """The sensors' zero at rest before the first coupled trial (session/tare.py);
        returns why it failed ("" when done)."""
        self.emit(RunnerEvent.TARE, plan=plan.label, duration_s=TARE_S,
                  message="sensor zero: the subject keeps the leg still")
        tare = take_tare(dev, plan, self.ctl_params.dt, self.s.rig.drive.imu_rate_hz,
                         self.s.store)
        if tare.zero is None:
            return tare.why
        self.sensor_zero = tare.zero
        self.emit(RunnerEvent.TARED, tau_offset=tare.zero[0], imu_bias=tare.zero[1])
        return ""

    def set_omega_ref(self, plan: TrialPlan, data: np.ndarray) -> None:
        pv, task = self.s.protocol.preferred_velocity, self.s.protocol.task
        t, Om = data[:, CH["t"]], data[:, CH["Omega_h"]]
        tail = Om[t >= pv.discard_initial_s]
        pref = float(np.mean(tail) if pv.statistic == "mean" else np.median(tail))
        self.Omega_ref = task.target_speed_factor * pref
        self.s.store.set_value("Omega_pref", pref, {"trial": plan.seq, "how": pv.statistic})
        self.s.store.set_value("Omega_ref", self.Omega_ref,
                               {"trial": plan.seq, "factor": task.target_speed_factor})

    def set_ic(self, value: float, plan: TrialPlan, t: float, why: str) -> None:
        self.I_c_calibrated = float(value)
        self.s.store.set_value("I_c_calibrated", self.I_c_calibrated,
                               {"trial": plan.seq, "t_s": float(t), "set_by": why})
        self.emit(RunnerEvent.CALIBRATED, I_c=self.I_c_calibrated, why=why)
