"""The session log: every event, state change, command, fault, refusal, reset, note and
warning of a session, as it happens, in ``session.log.jsonl`` in the session folder.

One JSON object a line: ``time`` (ISO 8601 with the zone, ms), ``mono_s`` (the monotonic
clock: intervals that no clock change can bend), ``level``, ``event``, ``trial`` (the seq of
the trial running or next) and ``plan``, ``operator`` and ``source`` (who pressed it: the
operator id from the setup, through the operator window or headless), ``message`` (the line a
person reads) and ``data`` (the event's fields). Written through stdlib ``logging``: the file is
one handler; the CLI's messages and the operator window's log list are handlers on the same
records (:func:`message` is their one wording). Each line is one ``write`` then flushed and
fsynced, so a crash (SIGKILL included) loses at most the line being written and every line on
disk parses. A resumed session appends.
"""

from __future__ import annotations

import datetime as _dt
import itertools
import json
import logging
import os
import sys
import time
from pathlib import Path

from ..storage.sessionlog import LOG_FILE
from .events import RunnerEvent

#: events too frequent to log (the worker's 50 Hz status, each second of a countdown or rest)
QUIET = frozenset({RunnerEvent.STATUS, RunnerEvent.COUNTDOWN, RunnerEvent.REST})
WARNING_EVENTS = frozenset({"fault", "refused", "worker_silent", "error", "warning"})
_ids = itertools.count()


def _trial_ended(i: dict) -> str:
    t_c = i.get("t_c")
    return f"ended {i.get('plan')}: {i.get('outcome')}" + (
        f", t_c = {t_c:.2f} s" if isinstance(t_c, float) else "")


def _fields(i: dict, skip: tuple = ()) -> str:
    return ", ".join(f"{k} {v}" for k, v in i.items() if k not in skip)


#: each event's wording, one entry a kind (an event without one: its name and its fields)
WORDING = {
    "trial_started": lambda i: f"started {i.get('plan')}",
    "trial_ended": _trial_ended,
    "fault": lambda i: f"FAULT: {i.get('reason')}",
    "error": lambda i: f"FAULT: {i.get('reason')}",
    "refused": lambda i: f"refused: {i.get('reason')}",
    "calibrated": lambda i: f"calibrated I_c = {i['I_c']:.3f} kg·m² ({i['why']})",
    "tare": lambda i: f"{i['message']} ({i['duration_s']:.1f} s)",
    "tared": lambda i: (f"sensor zero: torque {i['tau_offset']:+.3f} N·m, IMU "
                        f"{i['imu_bias']:+.3f} rad/s²"),
    "worker_silent": lambda i: f"worker silent for {i['silent_s'] * 1e3:.0f} ms",
    "note": lambda i: f"note: {i.get('text')}",
    "command": lambda i: f"{i.get('action')} pressed",
    "state": lambda i: f"state {i.get('old')} -> {i.get('new')}",
    "skipped": lambda i: f"skipped {i.get('plan')}",
    "rig": lambda i: f"rig at the {i.get('at')}: {_fields(i, ('at',))}",
    "notice": lambda i: str(i.get("message")),
    "warning": lambda i: f"WARNING: {i.get('message')}",
    "session": lambda i: (f"session {i.get('opened')}: protocol {i.get('protocol')}, rig "
                          f"{i.get('rig')}, {i.get('clock')} clock, {i.get('folder')}"),
    "device": lambda i: (f"device worker up: backend {i.get('backend')}, {i.get('clock')} "
                         f"clock, {i.get('policy')}"),
    "worker_closed": lambda i: "device worker closed (torque off, bus closed)",
}


def message(what: str, info: dict) -> str:
    """The one human-readable line of an event (the CLI, the operator window, the log)."""
    wording = WORDING.get(what)
    return wording(info) if wording else f"{what}: {_fields(info)}"


class JsonLines(logging.Handler):
    """One JSON object a line, appended, flushed and fsynced as each record comes (the file
    is opened for each record: a session's records are few, and no descriptor is held by a
    session that is done)."""

    def __init__(self, path: Path):
        super().__init__(logging.DEBUG)
        self.path = Path(path)
        self.path.touch()
        self._warned = False

    def handleError(self, record: logging.LogRecord) -> None:  # noqa: N802 (logging's name)
        """One line, once: a log that cannot be written must not stop the session."""
        if not self._warned:
            self._warned = True
            print(f"exotrial: the session log {self.path} could not be written "
                  f"({sys.exc_info()[1]}); the session goes on", file=sys.stderr)

    def emit(self, record: logging.LogRecord) -> None:
        line = (json.dumps(entry(record), default=_plain, ensure_ascii=False) + "\n").encode()
        try:
            fd = os.open(self.path, os.O_WRONLY | os.O_APPEND | os.O_CREAT, 0o644)
            try:
                os.write(fd, line)  # one write: a kill lands between lines, not inside one
                os.fsync(fd)
            finally:
                os.close(fd)
        except OSError:  # a full disk must not stop the session: this record is lost
            self.handleError(record)


def entry(record: logging.LogRecord) -> dict:
    """A record as the log keeps it (the file's line, a memory log's item)."""
    return {"time": _dt.datetime.fromtimestamp(record.created).astimezone().isoformat(
                timespec="milliseconds"),
            "mono_s": round(getattr(record, "mono_s", time.monotonic()), 6),
            "level": record.levelname, "event": getattr(record, "event", "log"),
            "trial": getattr(record, "trial", None), "plan": getattr(record, "plan", ""),
            "operator": getattr(record, "operator", ""),
            "source": getattr(record, "source", ""), "message": record.getMessage(),
            "data": getattr(record, "data", {})}


class MemoryLines(logging.Handler):
    """The log of a session kept in memory (storage/memory.py): its entries, in a list."""

    def __init__(self) -> None:
        super().__init__(logging.DEBUG)
        self.entries: list[dict] = []

    def emit(self, record: logging.LogRecord) -> None:
        self.entries.append(entry(record))


def _plain(value):
    """JSON for what events carry: numpy scalars and arrays, paths, enums."""
    if hasattr(value, "tolist"):
        return value.tolist()
    return str(value)


class SessionLog:
    """A session's logger (``exotrial.session.<n>``, propagating to ``exotrial.session``, where
    the CLI attaches its handler) with the file handler on its folder."""

    def __init__(self, folder: Path, operator: str = "", subject: str = "",
                 in_memory: bool = False):
        self.path = Path(folder) / LOG_FILE
        self.operator, self.subject = operator, subject
        self.source = "headless"  # the operator window sets "operator window"
        # not registered with logging's manager (which keeps every logger for ever): its
        # records still reach the handlers of "exotrial.session" (the CLI's) and above
        self.logger = logging.Logger(f"exotrial.session.{next(_ids)}", logging.DEBUG)
        self.logger.parent = logging.getLogger("exotrial.session")
        self.file: JsonLines | MemoryLines = MemoryLines() if in_memory else JsonLines(self.path)
        self.logger.addHandler(self.file)

    @property
    def empty(self) -> bool:
        """Nothing logged yet (a new session; a resumed one has its earlier lines)."""
        if isinstance(self.file, MemoryLines):
            return not self.file.entries
        return self.path.stat().st_size == 0

    def event(self, what: str, info: dict, trial: int | None = None, plan: str = "") -> None:
        level = logging.WARNING if what in WARNING_EVENTS else logging.INFO
        self.logger.log(level, "%s", message(what, info), extra={
            "event": what, "data": info, "trial": trial, "plan": plan,
            "operator": self.operator, "source": self.source, "subject": self.subject,
            "mono_s": time.monotonic()})

