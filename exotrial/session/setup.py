"""Building a session from files: protocol, rig, subject, data folder (new or resumed)."""

from __future__ import annotations

import hashlib
from pathlib import Path

from ..device.rigfile import load_rig
from ..protocol import load_protocol, parse_protocol
from ..storage import SessionStore, open_session
from .provenance import git_commit
from .runner import Session, SessionRunner


def new_session(protocol: str | Path, rig: str | Path, subject: str, out: str | Path,
                seed: int = 1, operator: str = "", clock: str = "fast") -> SessionRunner:
    """Validate the inputs, create the session folder and return a runner at the first trial."""
    p = load_protocol(protocol)
    r = load_rig(rig)
    text = Path(protocol).read_text(encoding="utf-8")
    meta = {"operator": operator, "protocol_file": str(protocol), "protocol_text": text,
            "protocol_sha256": hashlib.sha256(text.encode()).hexdigest(),
            "rig_file": str(rig), "rig": r.model_dump(), "seed": seed,
            "software_commit": git_commit(), "protocol": p.model_dump(mode="json")}
    store = SessionStore.create(Path(out), subject, meta)
    return SessionRunner(Session(p, text, r, store, seed), clock)


def resume_session(folder: str | Path, clock: str = "fast") -> SessionRunner:
    """Continue an interrupted session with the values it had (Omega_ref, calibrated I_c)."""
    store = open_session(folder)
    m = store.manifest
    p = parse_protocol(m["protocol_text"], m.get("protocol_file", "<session>"))
    r = load_rig(m["rig_file"]) if Path(m["rig_file"]).exists() else None
    from ..device.rigfile import RigFile

    rig = r or RigFile.model_validate(m["rig"])
    return SessionRunner(Session(p, m["protocol_text"], rig, store, int(m.get("seed", 1))), clock)
