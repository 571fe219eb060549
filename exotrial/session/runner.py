"""Session runner: executes a schedule, trial by trial, with operator actions (no Qt).

The state machine is data (:data:`ALLOWED`): every change goes through :meth:`_set_state`, and an
operator action not allowed in the current state raises :class:`ActionRefused` with the reason.
Events go to subscribers (the CLI's progress line, the GUI, tests).
"""

from __future__ import annotations

import contextlib
import datetime as _dt
import threading
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from enum import StrEnum
from pathlib import Path

import numpy as np

from ..control.params import ControllerParams
from ..device.client import DeviceClient, TrialRefused, WorkerDied
from ..device.config import safety_limits, worker_config
from ..device.in_process import InProcessDevice, in_process_device
from ..device.messages import Command, Event
from ..device.rigfile import RigFile
from ..device.trial import CH, CHANNELS, TrialSpec
from ..jit.cache import first_run_notice
from ..kernel.schedule import ic_at
from ..protocol import Condition, Protocol, TrialPlan, expand
from ..storage import SessionStore, StorageError
from ..storage.store import TrialKept
from ..taskmath import time_to_zero_error
from .events import RunnerEvent
from .log import QUIET, SessionLog
from .provenance import loop_timing, plan_attrs


class State(StrEnum):
    READY = "READY"  # between trials, waiting for "start next"
    RUNNING = "RUNNING"
    PAUSED = "PAUSED"
    FAULT = "FAULT"
    DONE = "DONE"


ALLOWED: dict[State, set[State]] = {
    State.READY: {State.RUNNING, State.PAUSED, State.FAULT, State.DONE},
    State.RUNNING: {State.READY, State.FAULT, State.DONE},
    State.PAUSED: {State.READY, State.FAULT},
    State.FAULT: {State.READY},
    State.DONE: set(),
}

#: operator action -> states where it is allowed
ACTIONS: dict[str, set[State]] = {
    "start_next": {State.READY}, "pause": {State.READY, State.RUNNING},
    "resume": {State.PAUSED}, "skip": {State.READY}, "repeat": {State.READY},
    "stop": {State.READY, State.RUNNING, State.PAUSED}, "reset": {State.FAULT},
    "abort": {State.RUNNING},
    "mark_difficulty": {State.RUNNING}, "note": set(State),
}


MAX_TRIES = 3  # headless: consecutive faults of one trial before the session stops
#: the sensors' tare before the first coupled trial: 0.3 s for the drive's enable transient,
#: then 1.2 s averaged (torque noise 0.03 N·m RMS -> its mean to ~1e-3; ours, not the paper's)
TARE_S, TARE_SETTLE_S = 1.5, 0.3
#: trials that later ones depend on: one that did not complete is next again (never skipped)
REQUIRED = {Condition.PREFERRED: "Omega_ref", Condition.CALIBRATION: "the calibrated I_c"}


class ActionRefused(RuntimeError):  # noqa: N818 (reads as the event it is)
    """An operator action that is not allowed now; ``str()`` says why."""


@dataclass
class TrialResult:
    plan: TrialPlan
    #: complete | aborted | incomplete | failed (not recorded) | refused (never ran) | kept (ran,
    #: not yet written: the disk was full; written at Reset or on resume)
    outcome: str
    t_c: float | None
    path: Path | None
    fault: str = ""


@dataclass
class Session:
    protocol: Protocol
    protocol_text: str
    rig: RigFile
    store: SessionStore
    seed: int = 1
    spread: float = 1.0  # the simulated population's (sim/population.draw)
    plans: tuple[TrialPlan, ...] = field(init=False)

    def __post_init__(self) -> None:
        self.plans = expand(self.protocol)


class SessionRunner:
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
        self._restore_values()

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
        came_up = {k: info[k] for k in ("drive_identity", "eds", "bus_load", "watchdog",
                                        "commissioning", "host", "sensors", "sensor_nodes",
                                        "bus") if info.get(k)}
        if came_up and store.manifest.get("rig_came_up") != came_up:
            store.manifest["rig_came_up"] = came_up
            store.save_manifest()

    def close(self) -> None:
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

    def check(self, action: str) -> str | None:
        """None if the action is allowed now, else the reason it is not."""
        if self.state not in ACTIONS[action]:
            return f"'{action}' is not allowed while {self.state.value}"
        if action == "mark_difficulty" and self._current_condition() is not Condition.CALIBRATION:
            return "'mark_difficulty' is only for calibration trials"
        if action in ("start_next", "skip") and self.next_index >= len(self.s.plans):
            return "the schedule is complete"
        if action == "start_next":
            return self._why_it_cannot_run(self.s.plans[self.next_index])
        plan = self.s.plans[self.next_index] if self.next_index < len(self.s.plans) else None
        if action == "skip" and plan is not None and self._still_required(plan.condition):
            return (f"{plan.label} cannot be skipped: later trials need the value it sets "
                    f"({REQUIRED[plan.condition]}), which is not set yet")
        if action == "repeat" and not self.results:
            return "no trial to repeat yet"
        return None

    def _still_required(self, condition: Condition) -> bool:
        """Whether trials of ``condition`` set a value later ones need that is not set yet."""
        return ((condition is Condition.PREFERRED and self.Omega_ref is None)
                or (condition is Condition.CALIBRATION and self.I_c_calibrated is None))

    def _why_it_cannot_run(self, plan: TrialPlan) -> str | None:
        """Why ``plan`` cannot run yet: a value an earlier, required trial sets is missing."""
        if plan.task == "sprint" and self.Omega_ref is None:
            return (f"{plan.label} needs Omega_ref, which the preferred-velocity trial sets: "
                    "it has not completed")
        if plan.needs_calibrated_ic and self.I_c_calibrated is None:
            return f"{plan.label} needs the calibrated I_c: the calibration has not completed"
        return None

    def _require(self, action: str) -> None:
        """Every operator action passes here: logged with who pressed it, refused with why."""
        self.emit(RunnerEvent.COMMAND, action=action)
        reason = self.check(action)
        if reason:
            self.log_refused(action, reason)
            raise ActionRefused(reason)

    def log_refused(self, action: str, reason: str) -> None:
        """An action refused (here, or by a view that asked ``check`` first): logged."""
        self.emit(RunnerEvent.REFUSED, action=action, reason=reason)

    # ---- operator actions ---------------------------------------------------------------
    def pause(self) -> None:
        """Takes effect between trials (the safe default with a subject on the rig)."""
        self._require("pause")
        if self.state is State.RUNNING:
            self._pause_requested = True
        else:
            self._set_state(State.PAUSED)

    def resume(self) -> None:
        self._require("resume")
        self._set_state(State.READY)

    def skip(self) -> None:
        self._require("skip")
        plan = self.s.plans[self.next_index]
        self.next_index += 1
        self.emit(RunnerEvent.SKIPPED, plan=plan.label, seq=plan.seq)

    def repeat(self) -> None:
        self._require("repeat")
        self.next_index = self.results[-1].plan.seq

    def mark_difficulty(self) -> None:
        """The subject reports difficulty reversing the leg: calibration ends now."""
        self._require("mark_difficulty")
        self._marked = True
        self.open_device().send(Command.DIFFICULTY)

    def abort(self) -> None:
        """Abort the running trial: it is recorded as aborted; torque goes to zero."""
        self._require("abort")
        self.open_device().send(Command.ABORT)

    def note(self, text: str) -> None:
        """An operator's note: into the log and the manifest with its time and trial, and
        into the next trial file written."""
        at = _dt.datetime.now().astimezone().isoformat(timespec="seconds")
        self.emit(RunnerEvent.NOTE, text=text)
        self.notes.append(text)
        self._trial_notes.append(text)
        plan = self._running or (self.s.plans[self.next_index]
                                 if self.next_index < len(self.s.plans) else None)
        self.s.store.manifest.setdefault("notes", []).append(
            {"text": text, "at": at, "trial": plan.seq if plan else None})
        self.s.store.save_manifest()

    def stop(self) -> None:
        """Operator stop: torque to zero in the worker's next tick, latched until reset."""
        self._require("stop")
        self.open_device().send(Command.OPERATOR_STOP)
        self._stopped = True
        if self.state is not State.RUNNING:  # a running trial ends and reports the fault
            self._set_state(State.FAULT)
            self.emit(RunnerEvent.FAULT, reason="operator stop")

    def cancel(self, reason: str = "interrupted") -> None:
        """Headless (Ctrl-C, a study stopping): finish now and keep what is recorded. A running
        trial is aborted (its samples so far are written, as after Abort); ``run_all`` then
        stops before the next trial, the session resumable."""
        self._cancelled = reason
        if self.state is State.RUNNING and self.device is not None:
            with contextlib.suppress(WorkerDied):
                self.device.send(Command.ABORT)

    def reset(self) -> None:
        """Clear a latched fault in the worker (filters and reference restart from rest);
        first, a trial a full disk kept out of the folder is written (or the fault stays)."""
        self._require("reset")
        if self._kept is not None:
            try:
                path = self.s.store.write_kept(self._kept)
            except StorageError as e:
                self.emit(RunnerEvent.FAULT,
                          reason=f"reset: the kept trial still cannot be written: {e}")
                return
            self._kept = None
            self._restore_values()  # the values it sets, and the next trial, from the folder
            self.state = State.FAULT  # (_restore_values marks a finished schedule DONE)
            self.emit(RunnerEvent.NOTICE, message=f"the kept trial is written: {path.name}")
        dev = self.open_device()
        dev.send(Command.RESET)
        _, info = dev.wait_for(Event.RESET_DONE, timeout=5)
        if info.get("fault"):  # the rig's own fault would not clear: stay in FAULT, say why
            self.emit(RunnerEvent.FAULT, reason=f"reset failed: {info['fault']}")
            return
        self._idle_fault = ""
        self._stopped = False
        self._set_state(State.READY)
        if self.next_index >= len(self.s.plans):  # the kept trial was the last one
            self._set_state(State.DONE)

    # ---- running trials -----------------------------------------------------------------
    def _current_condition(self) -> Condition | None:
        return self._running.condition if self._running else None

    def start_next(self) -> TrialResult:
        """Run the next planned trial to its end through the worker, and record it."""
        with self._state_lock:  # an idle fault from the worker's thread cannot slip in between
            self._require("start_next")
            self.s.store.check_free()  # refuse before the subject starts, not after
            plan = self.s.plans[self.next_index]
            self._running = plan
            self._set_state(State.RUNNING)
        self.emit(RunnerEvent.RIG, at="trial start", **_rig_status(self.idle_status))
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
        """At the end of the first sprint block: if the subject caught the target in fewer
        than half of its complete trials, the Ω_ref factor may be too high for this person
        (the paper's six caught it in every trial). Said once, as a warning in the log and
        the operator window."""
        sprints = [p for p in self.s.plans if p.task == "sprint"]
        if self._warned_target or not sprints or plan.block != sprints[0].block:
            return
        nxt = self.s.plans[self.next_index] if self.next_index < len(self.s.plans) else None
        if nxt is not None and nxt.block == plan.block:
            return  # the block is not over yet
        done = [r for r in self.results if r.plan.block == plan.block
                and r.outcome == "complete" and r.plan.task == "sprint"]
        caught = sum(r.t_c is not None for r in done)
        if done and caught < len(done) / 2:
            self._warned_target = True
            factor = self.s.protocol.task.target_speed_factor
            self.emit(RunnerEvent.WARNING, message=(
                f"the target was caught in {caught} of {len(done)} sprint trials of the first "
                f"block: Omega_ref ({self.Omega_ref:.2f} rad/s, {factor} x the preferred "
                "speed) may be too high for this subject"))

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
        task = self.s.protocol.task
        Omega_ref = 0.0
        if plan.task == "sprint":
            if self.Omega_ref is None:
                raise RuntimeError("Omega_ref is not set: the preferred-velocity step must run")
            Omega_ref = self.Omega_ref
        return TrialSpec(plan.duration_s, plan.coupled, plan.task == "sprint",
                         plan.ic_profile(self.I_c_calibrated), Omega_ref, task.rms_window_s)

    def _run(self, plan: TrialPlan) -> TrialResult:
        spec = self._spec(plan)
        dev = self.open_device()
        if plan.coupled and self.sensor_zero is None:
            why = self._tare(dev, plan)
            if why:
                self.emit(RunnerEvent.FAULT, reason=why)
                return TrialResult(plan, "refused", None, None, why)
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

        started_at = _dt.datetime.now().astimezone().isoformat(timespec="milliseconds")
        try:
            data, info = dev.run_trial(spec, tap, self._device_event, calibrating=calib)
        except TrialRefused as e:  # nothing ran (a fault latched, e.g. between trials)
            self.emit(RunnerEvent.REFUSED, action="start_next", reason=str(e))
            self.emit(RunnerEvent.FAULT, reason=str(e))
            return TrialResult(plan, "refused", None, None, str(e))
        except WorkerDied as e:  # keep what arrived, say what happened
            data = np.concatenate(received) if received else np.empty((0, len(CHANNELS)))
            info = {"done": False, "difficulty": False, "fault": str(e), "events": [],
                    "stop_reason": "", "missed_samples": 0}
            self.device = None
        self.emit(RunnerEvent.RIG, at="trial end", **_rig_status({
            "samples": len(data), "done": info.get("done"), "stop_reason":
            info.get("stop_reason", ""), "fault": info.get("fault", ""),
            **({"theta": float(data[-1, CH["theta"]]), "tau_s": float(data[-1, CH["tau_s"]])}
               if len(data) else {})}))
        difficulty = calib and bool(info.get("difficulty"))
        outcome = ("complete" if info["done"] or difficulty
                   else "incomplete" if "worker" in info["fault"] else "aborted")
        fault = info["fault"] or ("operator stop" if self._stopped else "")
        t_c = (time_to_zero_error(data[:, CH["t"]], data[:, CH["e_x"]])
               if plan.task == "sprint" and len(data) > 1 else None)
        attrs = {"outcome": outcome, "started_at": started_at,
                 "planned_duration_s": plan.duration_s,
                 "actual_duration_s": len(data) * self.ctl_params.dt,
                 "Omega_ref": spec.Omega_ref, "I_c_profile": np.array(spec.ic_profile),
                 "fault": fault, "stop_reason": info.get("stop_reason", ""),
                 "t_c": np.nan if t_c is None else t_c,
                 "rms_window_s": spec.rms_window_s, "dt": self.ctl_params.dt,
                 **loop_timing(data[:, CH["period"]], self.ctl_params.dt),
                 "missed_samples": int(info.get("missed_samples", 0)),
                 "compute_median_s": float(info.get("compute_median_s", np.nan)),
                 "compute_max_s": float(info.get("compute_max_s", np.nan)),
                 "clock": self.clock, "policy": getattr(dev, "policy", ""),
                 "difficulty_reported": bool(difficulty),
                 "tau_offset_applied": spec.tau_offset, "imu_bias_applied": spec.imu_bias,
                 "operator_notes": "\n".join(self._trial_notes)}
        self._trial_notes = []
        for extra in self.trial_extras:  # e.g. the GUI's frame timing of this trial
            attrs.update(extra())
        try:
            path = self.s.store.write_trial(plan_attrs(plan), CHANNELS, data, attrs,
                                            info.get("events", []))
        except TrialKept as e:  # ran, not written: kept (memory, spill file) until it can be
            self._kept = e
            self.emit(RunnerEvent.FAULT, reason=str(e))
            return TrialResult(plan, "kept", t_c, e.spilled, str(e))
        except StorageError as e:  # the trial failed to record: say so, stop, keep the rest
            self.emit(RunnerEvent.FAULT, reason=str(e))
            return TrialResult(plan, "failed", t_c, None, str(e))
        if plan.condition is Condition.PREFERRED and outcome == "complete":
            self._set_omega_ref(plan, data)
        if difficulty:
            t = data[-1, CH["t"]]
            who = ("operator: subject reports difficulty" if self._marked
                   else "simulated subject reported difficulty")
            self._set_ic(ic_at(spec.ic_profile, t), plan, t, who)
        self._marked = False
        if fault:
            self.emit(RunnerEvent.FAULT, reason=fault)
        if self.clock == "realtime" and not fault:
            self._wait(RunnerEvent.REST, self.s.protocol.task.rest_s, plan)
        return TrialResult(plan, outcome, t_c, path, fault)

    @property
    def idle_status(self) -> dict:
        """The rig between trials (angle, torque sensor, IMU, drive state, ...), newest first
        come; a view polls it at its own rate (``{}`` before the worker has started)."""
        return self.device.idle_status if self.device is not None else {}

    def _idle_event(self, what: str, info: dict) -> None:
        """From the worker between trials (its event thread): a fault found while idle stops
        the session at once. The ~20 Hz status is kept by the client, not broadcast."""
        if what != Event.FAULT:
            return
        with self._state_lock:
            self._idle_fault = info["reason"]
            if self.state in (State.READY, State.PAUSED):
                self._set_state(State.FAULT)
        self.emit(RunnerEvent.FAULT, **info)

    def _device_event(self, what: str, info: dict) -> None:
        if what in (Event.STATUS, Event.WORKER_SILENT, Event.FAULT):
            self.emit(RunnerEvent(what), **info)  # passed on under the same name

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
        if result.outcome == "refused" or (result.outcome != "complete"
                                           and self._still_required(plan.condition)):
            return plan.seq  # never ran, or later trials need its value: it runs again
        nxt = plan.seq + 1
        if plan.condition is Condition.CALIBRATION:
            rest = [p for p in self.s.plans[nxt:] if p.condition is Condition.CALIBRATION]
            if self.I_c_calibrated is not None:
                nxt += len(rest)
            elif not rest:  # ramp ended without a report: its limit is the value
                last = plan.ic_profile(None)[-1][1]
                self._set_ic(last, plan, plan.duration_s, "ramp limit reached, no report")
        return nxt

    def _tare(self, dev: DeviceClient | InProcessDevice, plan: TrialPlan) -> str:
        """The sensors' zero at rest, before the first coupled trial: the drive enabled at zero
        torque, the subject keeping still, 1.5 s; the means of the last 1.2 s are subtracted
        from every later reading. Returns why it failed ("" when done)."""
        dt = self.ctl_params.dt
        n = round(TARE_S / dt)
        self.emit(RunnerEvent.TARE, plan=plan.label, duration_s=TARE_S,
                  message="sensor zero: the subject keeps the leg still")
        spec = TrialSpec(TARE_S, True, False, ((0.0, 0.0),), 0.0, 1.0, excitation=(0.0,) * n,
                         rest=True)
        try:
            data, info = dev.run_trial(spec)
        except (TrialRefused, WorkerDied) as e:
            return f"sensor zero before {plan.label} failed: {e}"
        if not info["done"] or len(data) < n // 2:
            return (f"sensor zero before {plan.label} did not complete: "
                    f"{info.get('fault') or info.get('stop_reason') or 'stopped'}")
        rest = data[round(TARE_SETTLE_S / dt):]
        tau, acc = rest[:, CH["tau_s"]], rest[:, CH["acc"]]
        self.sensor_zero = (float(np.mean(tau)), float(np.mean(acc)))
        how = {"before_trial": plan.seq, "at": _dt.datetime.now().astimezone().isoformat(
            timespec="seconds"), "how": f"mean over {TARE_S - TARE_SETTLE_S:.1f} s at rest, "
            "drive enabled at zero torque, before the first coupled trial; subtracted from "
            "every later reading"}
        imu_samples = max(1.0, (TARE_S - TARE_SETTLE_S) * self.s.rig.drive.imu_rate_hz)
        self.s.store.set_value("tau_offset", self.sensor_zero[0], {
            **how, "noise_rms": float(np.std(tau)), "unit": "N m",
            "standard_error": float(np.std(tau) / np.sqrt(len(tau)))})
        self.s.store.set_value("imu_bias", self.sensor_zero[1], {
            **how, "noise_rms": float(np.std(acc)), "unit": "rad/s^2",
            "standard_error": float(np.std(acc) / np.sqrt(imu_samples))})
        self.emit(RunnerEvent.TARED, tau_offset=self.sensor_zero[0], imu_bias=self.sensor_zero[1])
        return ""

    def _set_omega_ref(self, plan: TrialPlan, data: np.ndarray) -> None:
        pv, task = self.s.protocol.preferred_velocity, self.s.protocol.task
        t, Om = data[:, CH["t"]], data[:, CH["Omega_h"]]
        tail = Om[t >= pv.discard_initial_s]
        pref = float(np.mean(tail) if pv.statistic == "mean" else np.median(tail))
        self.Omega_ref = task.target_speed_factor * pref
        self.s.store.set_value("Omega_pref", pref, {"trial": plan.seq, "how": pv.statistic})
        self.s.store.set_value("Omega_ref", self.Omega_ref,
                               {"trial": plan.seq, "factor": task.target_speed_factor})

    def _set_ic(self, value: float, plan: TrialPlan, t: float, why: str) -> None:
        self.I_c_calibrated = float(value)
        self.s.store.set_value("I_c_calibrated", self.I_c_calibrated,
                               {"trial": plan.seq, "t_s": float(t), "set_by": why})
        self.emit(RunnerEvent.CALIBRATED, I_c=self.I_c_calibrated, why=why)

    def _restore_values(self) -> None:
        """Resume: values and position from the manifest of an interrupted session."""
        m = self.s.store.manifest
        v = m.get("values", {})
        self.Omega_ref = v.get("Omega_ref", {}).get("value")
        self.I_c_calibrated = v.get("I_c_calibrated", {}).get("value")
        if "tau_offset" in v and "imu_bias" in v:
            self.sensor_zero = (v["tau_offset"]["value"], v["imu_bias"]["value"])
        done = [t["seq"] for t in m.get("trials", [])]
        self._recover_values(m)
        if done:
            last = self.s.plans[max(done)]
            self.next_index = max(done) + 1
            if last.condition is Condition.CALIBRATION and self.I_c_calibrated is not None:
                self.next_index = next((p.seq for p in self.s.plans[self.next_index:]
                                        if p.condition is not Condition.CALIBRATION),
                                       len(self.s.plans))
        complete = {t["seq"] for t in m.get("trials", []) if t.get("outcome") == "complete"}
        needed = [p.seq for p in self.s.plans
                  if self._still_required(p.condition) and p.seq not in complete]
        if needed and needed[0] < self.next_index:  # a required trial never completed
            self.next_index = needed[0]
        if self.next_index >= len(self.s.plans):
            self.state = State.DONE

    def _recover_values(self, m: dict) -> None:
        """A crash right after a trial was written may have lost the value it set: redo it."""
        from ..storage import read_trial

        for t in m.get("trials", []):
            plan = self.s.plans[int(t["seq"])]
            if t.get("outcome") != "complete":
                continue
            if plan.condition is Condition.PREFERRED and self.Omega_ref is None:
                ch = read_trial(self.s.store.folder / t["file"]).arrays
                self._set_omega_ref(plan, np.column_stack([ch[n] for n, _ in CHANNELS]))
            if plan.condition is Condition.CALIBRATION and self.I_c_calibrated is None:
                rec = read_trial(self.s.store.folder / t["file"])
                attrs, ch = rec.attrs, rec.arrays
                if attrs.get("difficulty_reported"):
                    self._set_ic(float(ch["I_c"][-1]), plan, float(ch["t"][-1]),
                                 "subject reported difficulty (recovered on resume)")


def _rig_status(status: dict) -> dict:
    """The rig's state for the log: rounded numbers, the drive's state as it says it."""
    return {k: (round(v, 4) if isinstance(v, float) else v) for k, v in status.items()}
