"""The session's states, the changes between them, and the operator's actions with the
states each is allowed in: data, read by the runner (every change and every action passes
its checks) and by the views (which buttons are live)."""

from __future__ import annotations

from enum import StrEnum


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


class Action(StrEnum):
    """An operator's action (a StrEnum: the log keeps its word)."""

    START_NEXT = "start_next"
    PAUSE = "pause"
    RESUME = "resume"
    SKIP = "skip"
    REPEAT = "repeat"
    STOP = "stop"
    RESET = "reset"
    ABORT = "abort"
    MARK_DIFFICULTY = "mark_difficulty"
    NOTE = "note"


#: operator action -> states where it is allowed
ACTIONS: dict[Action, set[State]] = {
    Action.START_NEXT: {State.READY}, Action.PAUSE: {State.READY, State.RUNNING},
    Action.RESUME: {State.PAUSED}, Action.SKIP: {State.READY}, Action.REPEAT: {State.READY},
    Action.STOP: {State.READY, State.RUNNING, State.PAUSED}, Action.RESET: {State.FAULT},
    Action.ABORT: {State.RUNNING}, Action.MARK_DIFFICULTY: {State.RUNNING},
    Action.NOTE: set(State),
}


class ActionRefused(RuntimeError):  # noqa: N818 (reads as the event it is)
    """An operator action that is not allowed now; ``str()`` says why."""
