"""The session's link to Lab Streaming Layer: made only when the rig file's ``lsl:`` asks for
something (so pylsl is imported only then), and the session's events as LSL markers."""

from __future__ import annotations

from typing import TYPE_CHECKING

from .events import RunnerEvent
from .states import Action

if TYPE_CHECKING:
    from ..lsl.session import SessionLsl


def open_lsl(runner) -> SessionLsl | None:
    """The runner's (session/runner.py) SessionLsl, its markers listening to the runner's
    events; None if unasked."""
    s = runner.s
    if not s.rig.lsl.wanted:  # pylsl (liblsl) is loaded only for a rig that asks for it
        return None
    from ..lsl.session import SessionLsl

    m = s.store.manifest
    lsl = SessionLsl(s.rig, s.store.folder.name, m.get("subject", ""), s.seed,
                     warn=lambda text: runner.emit(RunnerEvent.WARNING, message=text))
    runner.listeners.append(lambda what, info: _marker(lsl, what, info))
    return lsl


def _marker(lsl: SessionLsl, what: str, info: dict) -> None:
    """STOP, faults, notes, warnings and calibrations as markers (trial start and end, catch
    on and off are stamped on the trial's clock by SessionLsl itself)."""
    if what == RunnerEvent.COMMAND and info.get("action") == Action.STOP:
        lsl.marker("STOP")
    elif what == RunnerEvent.FAULT:
        lsl.marker(f"fault: {info.get('reason', '')}")
    elif what == RunnerEvent.NOTE:
        lsl.marker(f"note: {info.get('text', '')}")
    elif what == RunnerEvent.WARNING:
        lsl.marker(f"warning: {info.get('message', '')}")
    elif what == RunnerEvent.CALIBRATED:
        lsl.marker(f"calibrated I_c={info.get('I_c')}")
