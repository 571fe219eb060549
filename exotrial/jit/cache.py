"""Where the compiled kernels are kept, and whether they are there yet (light: no numba)."""

from __future__ import annotations

import functools
import hashlib
import os
import re
import sys
from importlib.metadata import version
from pathlib import Path

_PACKAGE = Path(__file__).resolve().parent.parent
#: modules whose constants the kernels compile in (beside the modules that hold kernels): an
#: edit there must not load a stale kernel
_CONSTANTS_FROM = tuple(_PACKAGE / f for f in ("trips.py", "channels.py", "jit/layout.py"))


def kernel_modules() -> list[Path]:
    """The package's modules that hold compiled functions (they import :func:`njit`)."""
    mark = re.compile(r"^from [.\w]*jit\.compiler import .*njit", re.M)
    return sorted(p for p in _PACKAGE.rglob("*.py") if mark.search(p.read_text("utf-8")))
FIRST_COMPILE_S = 20  # what compiling them takes, the first time on a machine (2-core VM: ~17 s)


@functools.cache
def cache_dir() -> Path:
    """Per source digest, so an edit or an upgrade never loads a stale kernel.
    ``EXOTRIAL_CACHE_DIR`` (or ``NUMBA_CACHE_DIR``) overrides the base, default
    ``~/.cache/exotrial``."""
    h = hashlib.sha256()
    for f in [*kernel_modules(), *_CONSTANTS_FROM]:  # the kernels and their constants
        h.update(os.path.relpath(f, _PACKAGE).encode() + f.read_bytes())
    h.update(f"{sys.version} numba {version('numba')}".encode())
    base = (os.environ.get("EXOTRIAL_CACHE_DIR") or os.environ.get("NUMBA_CACHE_DIR")
            or os.path.join(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache",
                            "exotrial"))
    path = Path(base) / f"kernels-{h.hexdigest()[:16]}"
    path.mkdir(parents=True, exist_ok=True)
    os.utime(path)  # last used now: what _prune goes by
    _prune(path)
    return path


def _prune(keep: Path, days: float = 30.0) -> None:
    """Other versions' kernels (~0.3 MB each) unused for ``days`` are removed."""
    import shutil
    import time

    for old in keep.parent.glob("kernels-*"):
        if old != keep and time.time() - old.stat().st_mtime > days * 86400:
            shutil.rmtree(old, ignore_errors=True)


def compiled_already() -> bool:
    """The kernels of this source are in the cache (False: the next worker compiles them)."""
    return any(cache_dir().rglob("*.nbi"))


def first_run_notice() -> str:
    """What to tell the operator when the next worker will compile (empty if it will not)."""
    if compiled_already():
        return ""
    return (f"first run of this exotrial on this machine: compiling the 1 kHz loop (about "
            f"{FIRST_COMPILE_S} s, once; kept in {cache_dir()})")
