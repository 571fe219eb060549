"""What crosses the pipe between the session side and the device worker, declared once.

A message is ``(name, payload)``: a :class:`Command` and one argument from the session side
(:class:`~.client.DeviceClient`), an :class:`Event` and a dict from the worker (:mod:`.worker`),
decoded on receipt into the event's dataclass (:func:`decode`): the session side reads fields,
never keys. The names are ``StrEnum`` members, so they compare equal to their strings and the
session log keeps its words. Each command's argument type is declared in :data:`ARGUMENT` (the
client refuses another). The worker sends each event as its dataclass below (one per
:class:`Event`, its fields the payload's keys; a record a backend or a probe makes, whose keys
are its own, travels in ``extra`` and is merged in flat), so a misspelt or missing field is an
error where it is sent, and a type checker holds every ``send`` to these declarations (``mypy``
in CI): a new message is added here or nowhere.
"""

from __future__ import annotations

from dataclasses import dataclass, field, fields
from enum import StrEnum
from typing import Any, ClassVar, NamedTuple


class Command(StrEnum):
    """Session side → worker: ``(Command, argument)``."""

    HEARTBEAT = "heartbeat"  # None: the session is alive (every 0.1 s; silence trips WATCHDOG)
    START_TRIAL = "start_trial"  # the TrialSpec as a dict
    CALIBRATING = "calibrating"  # bool: the next trial ends at the subject's difficulty report
    RESET = "reset"  # None: clear a latched fault (the backend's too, if its cause is gone)
    OPERATOR_STOP = "operator_stop"  # None: torque off now, latched
    ABORT = "abort"  # None: end the trial without a fault
    DIFFICULTY = "difficulty"  # None: the subject reported difficulty (the operator's button)
    HOST_LOSS = "host_loss"  # None: commissioning, the drive's reaction to a lost host
    HOST_PROBE = "host_probe"  # float, s: commissioning, the platform's 1 kHz timing
    SHUTDOWN = "shutdown"  # None: the drive disabled, the bus closed, the process ends


#: each command's one argument, by type (None: it takes none); the client refuses another
ARGUMENT: dict[Command, type | tuple[type, ...]] = {
    Command.HEARTBEAT: type(None), Command.START_TRIAL: dict, Command.CALIBRATING: bool,
    Command.RESET: type(None), Command.OPERATOR_STOP: type(None),
    Command.ABORT: type(None), Command.DIFFICULTY: type(None),
    Command.HOST_LOSS: type(None), Command.HOST_PROBE: (float, int),
    Command.SHUTDOWN: type(None)}


class Event(StrEnum):
    """Worker → session side: ``(Event, dict)``; the dict's keys are written beside each."""

    READY = "ready"  # policy, pid, spin_us, kernel_warm_s, the rig's came_up record, host, ...
    FAILED = "failed"  # reason: the rig did not come up (one line)
    HEARTBEAT = "heartbeat"  # t: the worker's answer to the session's heartbeat
    IDLE = "idle"  # the rig between trials (RigBackend.idle), ~20 Hz
    FAULT = "fault"  # reason, code (trips.py), idle (True: found between trials)
    REFUSED = "refused"  # reason: a trial not started (a latched fault, no commissioning)
    RESET_DONE = "reset_done"  # fault: what is left of the backend's own fault ("" none)
    STATUS = "status"  # t, I_c, flags: the running trial, ~50 Hz
    TRIAL_STARTED = "trial_started"  # n: the trial's ticks
    TRIAL_ENDED = "trial_ended"  # n, done, stop_reason, difficulty, fault, timing, sensors ...
    HOST_LOSS = "host_loss"  # the measured reaction (RigBackend.host_loss)
    HOST_PROBE = "host_probe"  # the platform's timing (host_timing.probe)
    # made by the session side's client itself, never sent by the worker
    WORKER_SILENT = "worker_silent"  # silent_s: nothing heard mid-trial for that long
    CLOSED = "_closed"  # the pipe closed (the worker is gone)


@dataclass(frozen=True)
class Message:
    """An event the worker sends: its :class:`Event` and its payload's fields."""

    event: ClassVar[Event]

    def payload(self) -> dict[str, Any]:
        """The dict that crosses the pipe: the fields, with ``extra`` (if any) merged flat."""
        out = {f.name: getattr(self, f.name) for f in fields(self) if f.name != "extra"}
        out.update(getattr(self, "extra", {}))
        return out


@dataclass(frozen=True)
class Ready(Message):
    """The worker is up; ``extra``: the rig's came_up record (identity, EDS, watchdog ...)."""

    event = Event.READY
    policy: str
    pid: int
    spin_us: float
    kernel_warm_s: float
    host: dict
    commissioning_refusal: str
    commissioning: dict | None
    bus_load: dict
    error_history: list[int] | None
    heartbeat: dict
    extra: dict = field(default_factory=dict)


@dataclass(frozen=True)
class Failed(Message):
    event = Event.FAILED
    reason: str  # one line: why the rig did not come up


@dataclass(frozen=True)
class Heartbeat(Message):
    event = Event.HEARTBEAT
    t: float  # the worker's monotonic clock


@dataclass(frozen=True)
class Idle(Message):
    """``extra``: the rig between trials (RigBackend.idle)."""

    event = Event.IDLE
    extra: dict = field(default_factory=dict)


@dataclass(frozen=True)
class Fault(Message):
    event = Event.FAULT
    reason: str
    code: int  # trips.py
    idle: bool = False  # found between trials


@dataclass(frozen=True)
class Refused(Message):
    event = Event.REFUSED
    reason: str  # why the trial did not start


@dataclass(frozen=True)
class ResetDone(Message):
    event = Event.RESET_DONE
    fault: str  # what is left of the backend's own fault ("" none)


@dataclass(frozen=True)
class Status(Message):
    event = Event.STATUS
    t: float
    I_c: float
    flags: int


@dataclass(frozen=True)
class TrialStarted(Message):
    event = Event.TRIAL_STARTED
    n: int  # the trial's ticks
    #: the worker's perf_counter as the trial's clock started (CLOCK_MONOTONIC on Linux, as
    #: LSL's local_clock): row k ran at this plus the sum of the rows' periods up to k
    clock_at_start: float = 0.0


class TrialEvent(NamedTuple):
    """Something that happened at a sample of a trial (an I_c switch, an operator's I_c)."""

    sample: int
    what: str
    value: float


@dataclass(frozen=True)
class TrialEnded(Message):
    """How a trial ended; ``timing``: its statistics (TrialTiming.stats)."""

    event = Event.TRIAL_ENDED
    n: int
    done: bool
    stop_reason: str
    difficulty: bool
    t_end: float
    fault: str
    fault_code: int  # trips.py (0: none)
    events: list[TrialEvent]
    fresh: dict
    sensors: dict
    timing: dict
    missed_samples: int = 0  # the session side's count: rows the ring lost (real time)


@dataclass(frozen=True)
class HostLoss(Message):
    """``extra``: the measured reaction (RigBackend.host_loss)."""

    event = Event.HOST_LOSS
    extra: dict = field(default_factory=dict)


@dataclass(frozen=True)
class HostProbe(Message):
    """``extra``: the platform's timing (host_timing.probe)."""

    event = Event.HOST_PROBE
    extra: dict = field(default_factory=dict)


@dataclass(frozen=True)
class WorkerSilent(Message):
    """Made by the session side's client: nothing heard mid-trial for ``silent_s``."""

    event = Event.WORKER_SILENT
    silent_s: float


@dataclass(frozen=True)
class Closed(Message):
    """Made by the session side's client: the pipe closed."""

    event = Event.CLOSED
    reason: str = ""


#: each event's dataclass
MESSAGES: dict[Event, type[Message]] = {
    cls.event: cls for cls in (Ready, Failed, Heartbeat, Idle, Fault, Refused, ResetDone, Status,
                               TrialStarted, TrialEnded, HostLoss, HostProbe, WorkerSilent,
                               Closed)}


def decode(what: str, payload: dict[str, Any]) -> Message:
    """A ``(name, payload)`` from the pipe as its event's dataclass: the declared fields by
    name, the rest in ``extra`` (an event without one refuses a key it does not declare)."""
    cls = MESSAGES[Event(what)]
    names = {f.name for f in fields(cls)}
    known = {k: v for k, v in payload.items() if k in names}
    rest = {k: v for k, v in payload.items() if k not in names}
    if rest and "extra" not in names:
        raise ValueError(f"event {what}: undeclared fields {sorted(rest)}")
    if rest:
        known["extra"] = rest
    if cls is TrialEnded:
        known["events"] = [TrialEvent(*e) for e in known.get("events", ())]
    return cls(**known)
