"""Getting the data out: a session as one NWB file, one MAT file or a folder of CSV files.

Every format reads the session through :func:`exotrial.storage.read_session` and writes the
same trials table and session time axis (:mod:`.timeline`).
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

from ..storage import RecordedSession, SessionTrial
from . import csvfiles, mat, nwb
from .mat import ExportError
from .nwb import Metadata, session_stem

WRITERS: dict[str, Callable[..., Path]] = {"nwb": nwb.write, "mat": mat.write,
                                           "csv": csvfiles.write}
SUFFIX = {"nwb": ".nwb", "mat": ".mat", "csv": ""}


def target(rs: RecordedSession, fmt: str, out: Path) -> Path:
    """Where the export of ``rs`` in ``fmt`` goes."""
    return Path(out) / f"{session_stem(rs)}{SUFFIX[fmt]}"


def export_session(rs: RecordedSession, fmt: str, out: Path,
                   on_trial: Callable[[SessionTrial], None] | None = None,
                   meta: Metadata | None = None, overwrite: bool = False) -> Path:
    """Export one session; refuses (ExportError) to replace an earlier export unless told."""
    if fmt not in WRITERS:
        raise ExportError(f"unknown format {fmt!r}: choose one of {', '.join(WRITERS)}")
    dest = target(rs, fmt, out)
    if dest.exists() and not overwrite:
        raise ExportError(f"{dest}: already exported; remove it or pass --overwrite")
    Path(out).mkdir(parents=True, exist_ok=True)
    if dest.exists():
        _remove(dest)
    return WRITERS[fmt](rs, Path(out), on_trial, meta)


def _remove(p: Path) -> None:
    import shutil

    if p.is_dir():
        shutil.rmtree(p)
    else:
        p.unlink()


__all__ = ["ExportError", "Metadata", "WRITERS", "export_session", "target"]
