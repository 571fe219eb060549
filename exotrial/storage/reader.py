"""Reading recorded data: the one path by which the analysis, the exporters and analysts' own
scripts load a trial or a session.

``read_trial(path)`` gives a trial's attributes, its channels as a pandas DataFrame indexed by
time (units kept in ``units`` and in ``channels.attrs["units"]``) and its events.
``read_session(folder)`` gives the manifest and every trial in order, each with a status:
nothing is skipped silently. Reading never writes: a trial file the manifest does not list (a
crash between the file's rename and the manifest update) is returned, flagged, not adopted.
"""

from __future__ import annotations

import json
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from functools import cached_property
from pathlib import Path
from typing import TYPE_CHECKING

import h5py
import numpy as np

from ..trips import Outcome
from .errors import StorageError
from .streams import StreamRecord, read_streams

if TYPE_CHECKING:  # pandas is imported where a table is made: the session side and the
    import pandas as pd  # workers' forkserver import this module, and pandas costs ~0.3 s

FORMAT = "exotrial-trial/1"
SESSION_FORMAT = "exotrial-session/1"

#: The status of a trial in a session, from its outcome or from why it could not be read.
COMPLETE, ABORTED, INCOMPLETE = Outcome.COMPLETE, Outcome.ABORTED, Outcome.INCOMPLETE
UNREADABLE, MISSING, UNLISTED = "unreadable", "missing", "not in manifest"


@dataclass
class RecordedTrial:
    """One trial file: ``attrs`` (plan, outcome, loop timing, ...), ``arrays`` (every channel
    as a numpy array, ``t`` included), ``units`` and ``events`` (sample, t, what, value)."""

    path: Path
    attrs: dict
    arrays: dict[str, np.ndarray]
    units: dict[str, str]
    #: the file's ``events`` table as stored (sample, what, value): :attr:`events` reads it
    event_rows: np.ndarray
    #: the other instruments' streams recorded with the trial, by name (storage/streams.py)
    streams: dict[str, StreamRecord] = field(default_factory=dict)

    @cached_property
    def events(self) -> pd.DataFrame:
        """The trial's events: sample, t (s), what, value (made when first read)."""
        return events_table(self.event_rows, self.attrs)

    @cached_property
    def channels(self) -> pd.DataFrame:
        """The channels indexed by time ``t`` (s); units in ``.attrs["units"]``."""
        import pandas as pd

        cols = {k: v for k, v in self.arrays.items() if k != "t"}
        df = pd.DataFrame(cols, index=pd.Index(self.arrays["t"], name="t"))
        df.attrs["units"] = dict(self.units)
        return df

    @property
    def outcome(self) -> str:
        return str(self.attrs.get("outcome", ""))


def _attr(v):
    if isinstance(v, bytes):
        return v.decode()
    return v.item() if getattr(v, "size", 0) == 1 and hasattr(v, "item") else v


def read_trial(path: str | Path) -> RecordedTrial:
    """One trial file; StorageError names the file and the problem (not exotrial's, truncated)."""
    path = Path(path)
    try:
        with h5py.File(path, "r") as f:
            if f.attrs.get("format") != FORMAT:
                raise StorageError(f"{path}: not an exotrial trial file (format "
                                   f"{f.attrs.get('format')!r})")
            attrs = {k: _attr(v) for k, v in f.attrs.items()}
            g = f["channels"]
            names = sorted(g, key=lambda k: (k != "t", k))  # time first
            arrays = {k: g[k][()] for k in names}
            units = {k: str(_attr(g[k].attrs.get("unit", ""))) for k in names}
            ev = f["events"][()] if "events" in f else np.empty(0)
            streams = read_streams(f)
    except OSError as e:
        raise StorageError(f"{path}: cannot be read as HDF5 ({e}); it may be truncated") from e
    except KeyError as e:
        raise StorageError(f"{path}: an exotrial trial file without {e}; it is damaged") from e
    if "t" not in arrays:
        raise StorageError(f"{path}: an exotrial trial file without its time channel 't'")
    return RecordedTrial(path, attrs, arrays, units, ev, streams)


def events_table(ev: np.ndarray, attrs: dict) -> pd.DataFrame:
    """A trial's events table as a DataFrame, its samples' times from the trial's ``dt``."""
    import pandas as pd

    dt = float(attrs.get("dt", 1e-3))
    samples = np.asarray(ev["sample"] if len(ev) else [], dtype=np.int64)
    return pd.DataFrame({
        "sample": samples, "t": samples * dt,
        "what": pd.Series([w.decode() if isinstance(w, bytes) else str(w)
                           for w in (ev["what"] if len(ev) else [])], dtype=object),
        "value": np.asarray(ev["value"] if len(ev) else [], dtype=float)})


def read_manifest(folder: str | Path) -> dict:
    """A session folder's manifest, checked (exists, parses, a format this version reads)."""
    folder = Path(folder)
    mf = folder / "session.json"
    if not mf.exists():
        raise StorageError(f"{folder}: not a session folder (no session.json)")
    try:
        manifest = json.loads(mf.read_text())
    except (json.JSONDecodeError, UnicodeDecodeError) as e:
        raise StorageError(f"{mf}: corrupt manifest ({e}); the trial files are intact") from e
    fmt = manifest.get("format") if isinstance(manifest, dict) else None
    if isinstance(fmt, str) and fmt.startswith("exotrial-session/") and fmt != SESSION_FORMAT:
        raise StorageError(f"{mf}: session format {fmt!r}, this exotrial reads "
                           f"{SESSION_FORMAT!r}: open it with the exotrial version that wrote "
                           f"it ({manifest.get('software_version', 'unknown')}) or a newer one")
    if fmt != SESSION_FORMAT:
        raise StorageError(f"{mf}: not an exotrial session manifest")
    return manifest


@dataclass
class SessionTrial:
    """One trial of a session: its manifest entry, its status and (if readable) its data."""

    file: str
    entry: dict
    status: str
    trial: RecordedTrial | None = None
    problem: str = ""

    @property
    def usable(self) -> bool:
        return self.trial is not None


@dataclass
class RecordedSession:
    """A session folder: ``manifest`` and its ``trials`` in order (read on first use)."""

    folder: Path
    manifest: dict
    entries: list[dict] = field(default_factory=list)
    partial_files: list[str] = field(default_factory=list)  # ``*.tmp``: writes a crash cut off
    _read: list[SessionTrial] | None = field(default=None, repr=False)

    @property
    def subject(self) -> str:
        return str(self.manifest.get("subject", ""))

    def iter_trials(self) -> Iterator[SessionTrial]:
        """Each trial in order, read one at a time (a study's sessions need not fit in RAM)."""
        for e in self.entries:
            yield _session_trial(self.folder, e)

    def read_all(self, on_trial: Callable[[SessionTrial], None] | None = None
                 ) -> list[SessionTrial]:
        """Every trial, read once and kept; ``on_trial`` after each (a progress bar)."""
        if self._read is None:
            read = []
            for st in self.iter_trials():
                read.append(st)
                if on_trial:
                    on_trial(st)
            self._read = read
        return self._read

    @property
    def trials(self) -> list[SessionTrial]:
        return self.read_all()

    @cached_property
    def log(self):
        """The session log (``session.log.jsonl``) as a table, a row an entry, oldest first:
        time, mono_s, level, event, trial, plan, operator, source, message, data (a pandas
        DataFrame; empty for a session recorded before sessions kept one)."""
        import pandas as pd

        from .sessionlog import read_log

        cols = ["time", "mono_s", "level", "event", "trial", "plan", "operator", "source",
                "message", "data"]
        return pd.DataFrame(read_log(self.folder), columns=cols)


def _session_trial(folder: Path, entry: dict) -> SessionTrial:
    name = entry["file"]
    if not (folder / name).exists():
        return SessionTrial(name, entry, MISSING, None, f"{folder / name}: listed in the "
                            "manifest but not on disk")
    try:
        rec = read_trial(folder / name)
    except StorageError as e:
        return SessionTrial(name, entry, UNREADABLE, None, str(e))
    status = UNLISTED if entry.get("_unlisted") else (rec.outcome or INCOMPLETE)
    problem = ("a complete trial file the manifest does not list (a crash before the manifest "
               "was updated)" if status == UNLISTED else "")
    return SessionTrial(name, entry, status, rec, problem)


def read_session(folder: str | Path) -> RecordedSession:
    """The manifest and every trial of a session folder, in order; never writes."""
    folder = Path(folder)
    manifest = read_manifest(folder)
    entries = [dict(t) for t in manifest.get("trials", [])]
    listed = {t["file"] for t in entries}
    for p in sorted(folder.glob("trial-*.h5")):
        if p.name not in listed:
            entries.append({"file": p.name, "_unlisted": True})
    entries.sort(key=lambda t: (_seq(t), t["file"]))
    partial = sorted(p.name for p in folder.glob("*.tmp"))
    return RecordedSession(folder, manifest, entries, partial)


def _seq(entry: dict) -> int:
    if "seq" in entry:
        return int(entry["seq"])
    try:  # trial-0012-ASSIST-3.h5
        return int(entry["file"].split("-")[1])
    except (IndexError, ValueError):
        return 1 << 30


def find_sessions(paths: list[str | Path]) -> list[Path]:
    """Session folders at or below each path (a session, a subject folder or a study folder)."""
    found: list[Path] = []
    for p in map(Path, paths):
        if not p.exists():
            raise StorageError(f"{p}: no such file or folder")
        if (p / "session.json").exists():
            found.append(p)
        elif p.is_dir():
            found += sorted(q.parent for q in p.rglob("session.json"))
        else:
            raise StorageError(f"{p}: not a session folder; give a folder with session.json")
    if not found:
        raise StorageError(f"no sessions (session.json) under {', '.join(map(str, paths))}")
    return found
