"""Building a session from files: protocol, rig, subject, data folder (new or resumed)."""

from __future__ import annotations

import functools
import hashlib
from pathlib import Path

from ..device.rigfile import RigFile, load_rig, parse_rig
from ..device.unreachable import RigUnreachable
from ..protocol import Protocol, ProtocolError, load_protocol, parse_protocol
from ..protocol.bundled import resolve
from ..provenance import software
from ..storage import SessionStore, open_session
from ..storage.memory import MemoryStore
from .leg import LEG_KEY, leg_model
from .runner import Session, SessionRunner


def bring_up(runner: SessionRunner, new: bool = True) -> None:
    """Start the device worker and bring the rig up before anything runs. A rig that never
    came up, or a drive on its own fault reaction without a matching commissioning record
    (drive_watchdog), raises RigUnreachable (one line for the operator); for a ``new`` session its
    folder, which holds nothing yet, is removed: no session exists for a rig that never ran."""
    try:
        refusal = runner.open_device().ready_info.get("commissioning_refusal")
        if refusal:  # a drive without 0x6007 and no matching commissioning record
            runner.close()
            raise RigUnreachable(f"rig {runner.s.store.manifest.get('rig_file', '')}: "
                                 f"{refusal}")
    except RigUnreachable:
        if new:
            runner.s.store.discard()
        raise


def new_session(protocol: str | Path, rig: str | Path, subject: str, out: str | Path,
                seed: int = 1, operator: str = "", clock: str = "fast",
                spread: float = 1.0) -> SessionRunner:
    """Validate the inputs, create the session folder and return a runner at the first trial.

    ``protocol`` and ``rig`` are paths or the names of bundled files (``demo``, ``sim``)."""
    protocol, rig = resolve("protocols", protocol), resolve("rigs", rig)
    p = load_protocol(protocol)
    r = load_rig(rig)
    text = protocol.read_text(encoding="utf-8")
    meta = _meta(p, text, str(protocol.resolve()), r, str(rig.resolve()), seed, spread,
                 operator, clock)
    store = SessionStore.create(Path(out), subject, meta)
    return SessionRunner(Session(p, text, r, store, seed, spread), clock)


def memory_session(protocol_text: str, rig_text: str, subject: str, seed: int = 1,
                   spread: float = 1.0, operator: str = "") -> SessionRunner:
    """A simulated session held in memory (storage/memory.py) on the simulated rig in this
    process (device/in_process.py): a study planner's, measured from memory and let go. The
    same trials as :func:`new_session` with ``clock="fast"`` for the same seed."""
    p, r = _parsed(protocol_text, rig_text)
    store = MemoryStore(subject, _meta(p, protocol_text, "<protocol>", r, "<rig>", seed, spread,
                                       operator, "fast"))
    return SessionRunner(Session(p, protocol_text, r, store, seed, spread), "fast",
                         in_process=True)


@functools.lru_cache(maxsize=8)
def _parsed(protocol_text: str, rig_text: str) -> tuple[Protocol, RigFile]:
    """A protocol's and a rig's text, validated once per process (a planner's worker runs
    hundreds of sessions of the same two files; a session only reads them)."""
    return (parse_protocol(protocol_text, "<protocol>"),
            parse_rig(rig_text, "<rig>", Path.cwd()))


def _meta(p: Protocol, text: str, protocol_file: str, r: RigFile, rig_file: str, seed: int,
          spread: float, operator: str, clock: str) -> dict:
    """What a session's manifest records of its inputs and software."""
    return {"operator": operator, "protocol_file": protocol_file,
            "protocol_text": text, "protocol_sha256": hashlib.sha256(text.encode()).hexdigest(),
            "rig_file": rig_file, "rig": r.model_dump(), "seed": seed,
            "population_spread": spread, LEG_KEY: leg_model(p, r, seed, spread),
            "software_commit": software()["commit"],
            "software": software(), "protocol": p.model_dump(mode="json"),
            # a person's trials are compressed (the write hides in the rest between trials); a
            # simulated session's, which its seed regenerates, are not: 5 ms a trial, not 35
            "compression": "gzip" if clock == "realtime" else "none"}


class RigChanged(ValueError):  # noqa: N818 (reads as the event it is)
    """A resume asked for other rig parameters than the session recorded: that is a new session."""


def resume_session(folder: str | Path, clock: str = "fast",
                   rig: str | Path | None = None) -> SessionRunner:
    """Continue an interrupted session with the values it had (Omega_ref, calibrated I_c) and
    the protocol and rig parameters its manifest recorded, never the files as they are now.

    If the rig file on disk has changed since, ``runner.notices`` says so and the recorded
    parameters are used; an explicit ``rig`` whose parameters differ is refused (RigChanged)."""
    store = open_session(folder)
    m = store.manifest
    p = parse_protocol(m["protocol_text"], m.get("protocol_file", "<session>"))
    recorded = RigFile.model_validate(m["rig"])
    notices = []
    if rig is not None:
        if load_rig(rig).model_dump() != recorded.model_dump():
            raise RigChanged(f"{rig}: its parameters differ from the ones this session recorded "
                             f"({m['rig_file']}); a rig change is a new session")
    elif Path(m["rig_file"]).is_file():
        try:
            changed = load_rig(m["rig_file"]).model_dump() != recorded.model_dump()
        except ProtocolError:
            changed = True
        if changed:
            notices.append(f"{m['rig_file']} has changed since this session started; going on "
                           "with the rig parameters the session recorded")
    runner = SessionRunner(Session(p, m["protocol_text"], recorded, store,
                                   int(m.get("seed", 1)),
                                   float(m.get("population_spread", 1.0))), clock,
                           resumed=True)
    runner.notices.extend(notices)
    return runner
