"""Where the compiled kernels are kept, and whether they are there yet (light: no numba)."""

from __future__ import annotations

import contextlib
import functools
import hashlib
import os
import re
import sys
from collections.abc import Callable, Iterator
from importlib.metadata import version
from pathlib import Path

_PACKAGE = Path(__file__).resolve().parent.parent
#: modules whose constants the kernels compile in (beside the modules that hold kernels): an
#: edit there must not load a stale kernel
_CONSTANTS_FROM = tuple(_PACKAGE / f for f in ("trips.py", "channels.py", "jit/layout.py",
                                                  "kernel/state.py"))


def kernel_modules() -> list[Path]:
    """The package's modules that hold compiled functions (they import :func:`njit`)."""
    mark = re.compile(r"^from [.\w]*jit\.compiler import .*njit", re.M)
    return sorted(p for p in _PACKAGE.rglob("*.py") if mark.search(p.read_text("utf-8")))
#: what compiling them takes, the first time on a machine (2-core VMs here, 2026-12-25,
#: bench/compile.py: 45-57 s in one process, ~35 s split over two by
#: exotrial.device.compile_ahead; more under the test suite's first test, beside other work)
FIRST_COMPILE_S = 40
#: written into the cache folder once every kernel is compiled: numba writes each function's
#: index as it compiles it, so files in the folder do not mean the compile is over (the
#: forkserver's compile had written its first ones ~3 s in, and the GUI, asking then, said
#: nothing of the minute-long wait that followed)
COMPLETE = "compiled"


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
    """Every kernel of this source is in the cache (False: the next worker compiles them, or
    is compiling them now)."""
    return (cache_dir() / COMPLETE).is_file()


def mark_compiled() -> None:
    """Record that every kernel is compiled (after a warm-up ran each one)."""
    stamp = cache_dir() / COMPLETE
    if not stamp.is_file():
        stamp.write_text(f"{compiled_count()} compiled functions\n", "utf-8")


def compiled_count() -> int:
    """How many compiled functions the cache holds so far (the compile's progress)."""
    return sum(1 for _ in cache_dir().rglob("*.nbi"))


def first_run_notice() -> str:
    """What to tell the operator when the next worker will compile (empty if it will not)."""
    if compiled_already():
        return ""
    return (f"first run of this exotrial on this machine: compiling the 1 kHz loop (about "
            f"{FIRST_COMPILE_S} s, once; kept in {cache_dir()})")


def compile_progress(started: float) -> tuple[str, int]:
    """The compile's progress since ``started`` (``time.monotonic()``): a line for the
    operator and a percentage estimated from the time it usually takes (at most 95 until
    the compile is done: the estimate is a machine's, not this one's)."""
    import time

    elapsed = time.monotonic() - started
    percent = 100 if compiled_already() else min(95, int(100 * elapsed / FIRST_COMPILE_S))
    return (f"compiling the 1 kHz loop: {compiled_count()} functions so far, {elapsed:.0f} s "
            f"(about {FIRST_COMPILE_S} s in all, once)"), percent


@contextlib.contextmanager
def progress_while(say: Callable[[str], object], every_s: float = 5.0) -> Iterator[None]:
    """While the body runs (the first worker starting, which compiles the kernels), ``say``
    the compile's progress every ``every_s`` seconds, from a thread, until the compile is
    done; nothing at all when the kernels are compiled already."""
    import threading
    import time

    if compiled_already():
        yield
        return
    started, stop = time.monotonic(), threading.Event()

    def tick() -> None:
        while not stop.wait(every_s) and not compiled_already():
            say(compile_progress(started)[0])

    ticker = threading.Thread(target=tick, name="compile-progress", daemon=True)
    ticker.start()
    try:
        yield
    finally:
        stop.set()
        ticker.join()
