"""The operator's actions on a session and what allows each: the part of
:class:`~.runner.SessionRunner` the buttons (and the headless runner) call.

Every action passes :meth:`OperatorActions._require`: logged with who pressed it, refused
with why where the state (:data:`~.states.ACTIONS`) or the schedule does not allow it. A view
calls :meth:`OperatorActions.do` with an :class:`~.states.Action`, never a method by name.
"""

from __future__ import annotations

import contextlib
import datetime as _dt
import threading
from typing import TYPE_CHECKING

from ..device import messages as msg_
from ..device.client import DeviceClient, WorkerDied
from ..device.in_process import InProcessDevice
from ..device.messages import Command, Event
from ..protocol import Condition, TrialPlan
from ..storage import StorageError
from ..storage.store import TrialKept
from .events import RunnerEvent
from .states import ACTIONS, Action, ActionRefused, State

if TYPE_CHECKING:
    from .model import Session, TrialResult

#: trials that later ones depend on: one that did not complete is next again (never skipped)
REQUIRED = {Condition.PREFERRED: "Omega_ref", Condition.CALIBRATION: "the calibrated I_c"}


class OperatorActions:
    """The operator's actions over the runner's state (declared here with its types; set in
    ``SessionRunner.__init__``)."""

    s: Session
    state: State
    next_index: int
    results: list[TrialResult]
    device: DeviceClient | InProcessDevice | None
    Omega_ref: float | None
    I_c_calibrated: float | None
    notes: list[str]
    _running: TrialPlan | None
    _kept: TrialKept | None
    _stopped: bool
    _cancelled: str
    _marked: bool
    _pause_requested: bool
    _idle_fault: str
    _trial_notes: list[str]
    _state_lock: threading.RLock

    def emit(self, what: RunnerEvent, **info) -> None:
        raise NotImplementedError  # runner.SessionRunner

    def _set_state(self, new: State) -> None:
        raise NotImplementedError  # runner.SessionRunner

    def open_device(self) -> DeviceClient | InProcessDevice:
        raise NotImplementedError  # runner.SessionRunner

    def start_next(self) -> TrialResult:
        raise NotImplementedError  # runner.SessionRunner

    def restore(self) -> None:
        raise NotImplementedError  # runner.SessionRunner

    def do(self, action: Action, text: str = "") -> None:
        """The operator's ``action`` (``text``: a note's); ActionRefused says why not."""
        run = {Action.START_NEXT: self.start_next, Action.PAUSE: self.pause,
               Action.RESUME: self.resume, Action.SKIP: self.skip, Action.REPEAT: self.repeat,
               Action.STOP: self.stop, Action.RESET: self.reset, Action.ABORT: self.abort,
               Action.MARK_DIFFICULTY: self.mark_difficulty,
               Action.NOTE: lambda: self.note(text)}[Action(action)]
        run()

    @property
    def running_plan(self) -> TrialPlan | None:
        """The trial running now (None between trials)."""
        return self._running

    def check(self, action: str) -> str | None:
        """None if the action is allowed now, else the reason it is not."""
        if self.state not in ACTIONS[Action(action)]:
            return f"'{action}' is not allowed while {self.state.value}"
        if action == "mark_difficulty" and self._current_condition() is not Condition.CALIBRATION:
            return "'mark_difficulty' is only for calibration trials"
        if action in ("start_next", "skip") and self.next_index >= len(self.s.plans):
            return "the schedule is complete"
        if action == "start_next":
            return self._why_it_cannot_run(self.s.plans[self.next_index])
        plan = self.s.plans[self.next_index] if self.next_index < len(self.s.plans) else None
        if action == "skip" and plan is not None and self.still_required(plan.condition):
            return (f"{plan.label} cannot be skipped: later trials need the value it sets "
                    f"({REQUIRED[plan.condition]}), which is not set yet")
        if action == "repeat" and not self.results:
            return "no trial to repeat yet"
        return None

    def still_required(self, condition: Condition) -> bool:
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
            self.restore()  # the values it sets, and the next trial, from the folder
            self.state = State.FAULT  # (restore marks a finished schedule DONE)
            self.emit(RunnerEvent.NOTICE, message=f"the kept trial is written: {path.name}")
        dev = self.open_device()
        dev.send(Command.RESET)
        done = dev.wait_for(Event.RESET_DONE, timeout=5)
        assert isinstance(done, msg_.ResetDone)
        if done.fault:  # the rig's own fault would not clear: stay in FAULT, say why
            self.emit(RunnerEvent.FAULT, reason=f"reset failed: {done.fault}")
            return
        self._idle_fault = ""
        self._stopped = False
        self._set_state(State.READY)
        if self.next_index >= len(self.s.plans):  # the kept trial was the last one
            self._set_state(State.DONE)

    def _current_condition(self) -> Condition | None:
        return self._running.condition if self._running else None
