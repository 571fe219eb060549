"""One ``.mat`` per session (MAT v5, ``scipy.io.savemat``) that Matlab and Octave load:
``session`` (a struct of the manifest's provenance) and ``trials`` (a 1×N struct array, one
element per readable trial: the trials-table fields, every channel as a column vector, ``units``
and ``events``).

MAT v5 stores a variable's size in 32 bits, so one variable must stay under 2 GiB: a session
of ~4 hours of 1 kHz data. A session beyond that is refused with the reason (export it as NWB
or CSV); exotrial does not write MAT 7.3.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import scipy.io

from ..storage import RecordedSession
from .nwb import session_stem
from .timeline import place, trial_row

V5_LIMIT_BYTES = 2**31 - 2**20  # a v5 variable's byte count is 32-bit; keep a margin for headers


class ExportError(RuntimeError):
    """An export that cannot be written, with the reason and what to do instead."""


def session_struct(rs: RecordedSession) -> dict:
    m = rs.manifest
    return {"subject": rs.subject, "session": rs.folder.name,
            "created_at": str(m.get("created_at", m.get("created", ""))),
            "protocol_name": str(m.get("protocol", {}).get("name", "")),
            "protocol_sha256": str(m.get("protocol_sha256", "")),
            "protocol_text": str(m.get("protocol_text", "")),
            "software_version": str(m.get("software_version", "")),
            "software_commit": str(m.get("software_commit", "")),
            "seed": -1 if m.get("seed") is None else int(m["seed"]),
            "rig_json": json.dumps(m.get("rig", {}), default=str),
            "values_json": json.dumps(m.get("values", {}), default=str),
            "left_out": np.array([f"{st.file}: {st.problem}" for st in rs.trials
                                  if st.trial is None], dtype=object)}


def trials_struct(rs: RecordedSession) -> np.ndarray:
    """The 1×N struct array of the session's readable trials."""
    placed = place(rs)
    elems = []
    for p in placed:
        rec = p.trial
        e = {**trial_row(p.st, p), "start_time": p.start_time, "stop_time": p.stop_time}
        e.update({k: np.asarray(v, dtype=float).reshape(-1, 1) for k, v in rec.arrays.items()})
        e["units"] = dict(rec.units)
        ev = rec.events
        e["events"] = {"sample": ev["sample"].to_numpy(float).reshape(-1, 1),
                       "t": ev["t"].to_numpy(float).reshape(-1, 1),
                       "what": np.array(ev["what"].tolist(), dtype=object).reshape(-1, 1),
                       "value": ev["value"].to_numpy(float).reshape(-1, 1)}
        elems.append(e)
    names = list(elems[0]) if elems else []
    arr = np.empty((1, len(elems)), dtype=[(n, object) for n in names])
    for i, e in enumerate(elems):
        for n in names:
            arr[0, i][n] = e[n]
    return arr


def write(rs: RecordedSession, out: Path, on_trial=None, meta=None) -> Path:
    """Write ``<out>/sub-S_ses-X.mat`` (via a temporary file)."""
    rs.read_all(on_trial)
    size = sum(a.nbytes for st in rs.trials if st.trial for a in st.trial.arrays.values())
    if size > V5_LIMIT_BYTES:
        raise ExportError(f"{rs.folder}: {size / 2**30:.1f} GiB of channels, over MAT v5's 2 GiB "
                          "per variable; export this session as nwb or csv")
    path = Path(out) / f"{session_stem(rs)}.mat"
    tmp = path.with_name(f".{path.stem}.writing.mat")
    scipy.io.savemat(tmp, {"session": session_struct(rs), "trials": trials_struct(rs)},
                     do_compression=True, oned_as="column", long_field_names=True)
    tmp.replace(path)
    return path
