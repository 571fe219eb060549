"""A trial that ran but could not be written to its session folder (the disk full, an I/O
error, a removed USB disk) is kept here, outside the folder, until it can be.

The spill folder is the user's cache (``$EXOTRIAL_SPILL_DIR``, else
``$XDG_CACHE_HOME/exotrial/spill``, else ``~/.cache/exotrial/spill``), one subfolder per session
named by a digest of the session folder's resolved path, so a resume of that folder finds what
is waiting for it without the session's own manifest (which the same full disk may keep from
being updated). Each kept trial is one ``.npz`` file (samples and events) with its plan and
attributes as JSON inside, written atomically; it is removed once the trial file is written.
"""

from __future__ import annotations

import hashlib
import io
import json
import os
from pathlib import Path

import numpy as np

from .streams import StreamRecord


def spill_root() -> Path:
    base = os.environ.get("EXOTRIAL_SPILL_DIR")
    if base:
        return Path(base)
    cache = os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache"
    return Path(cache) / "exotrial" / "spill"


def spill_dir(session_folder: Path) -> Path:
    digest = hashlib.sha256(str(Path(session_folder).resolve()).encode()).hexdigest()[:16]
    return spill_root() / f"{Path(session_folder).parent.name}-{Path(session_folder).name}-" \
                          f"{digest}"


def keep(session_folder: Path, name: str, plan_attrs: dict, channels: tuple, data: np.ndarray,
         attrs: dict, events: list, streams: list[StreamRecord] | None = None) -> Path:
    """Write one trial's record into the spill folder; return its path (OSError if even that
    fails: the caller still holds it in memory)."""
    folder = spill_dir(session_folder)
    folder.mkdir(parents=True, exist_ok=True)
    meta = {"name": name, "plan": plan_attrs, "channels": [list(c) for c in channels],
            "attrs": {k: (v.tolist() if isinstance(v, np.ndarray) else v)
                      for k, v in attrs.items()},
            "events": [[int(k), str(w), float(v)] for k, w, v in events],
            "session": str(Path(session_folder).resolve()),
            "streams": [s.meta() for s in streams or []]}
    arrays = {f"stream{i}_{k}": getattr(s, k) for i, s in enumerate(streams or [])
              for k in ("t", "data")}
    buf = io.BytesIO()
    np.savez(buf, data=data, meta=np.frombuffer(json.dumps(meta, default=str).encode(),
                                                dtype=np.uint8), **arrays)
    path = folder / (Path(name).stem + ".npz")
    tmp = path.with_name(path.name + ".tmp")
    with open(tmp, "wb") as f:
        f.write(buf.getvalue())
        f.flush()
        os.fsync(f.fileno())
    os.replace(tmp, path)
    return path


def waiting(session_folder: Path) -> list[Path]:
    """The trials kept for this session, oldest first."""
    folder = spill_dir(session_folder)
    return sorted(folder.glob("*.npz")) if folder.is_dir() else []


def load(path: Path) -> tuple[dict, tuple, np.ndarray, dict, list, list[StreamRecord]]:
    """(plan attrs, channels, samples, attrs, events, streams) of a kept trial, as given."""
    with np.load(path) as z:
        data = z["data"]
        meta = json.loads(z["meta"].tobytes().decode())
        streams = [StreamRecord.from_meta(m, z[f"stream{i}_t"], z[f"stream{i}_data"])
                   for i, m in enumerate(meta.get("streams", []))]
    attrs = {k: (np.array(v) if isinstance(v, list) else v) for k, v in meta["attrs"].items()}
    channels = tuple(tuple(c) for c in meta["channels"])
    events = [tuple(e) for e in meta["events"]]
    return meta["plan"], channels, data, attrs, events, streams


def done(path: Path) -> None:
    """The kept trial is in its session folder now: forget it."""
    path.unlink(missing_ok=True)
    if path.parent.is_dir() and not any(path.parent.iterdir()):
        path.parent.rmdir()
