"""The first compile split over two processes: while a worker compiles the simulated rig's
compiled loop, a second process compiles the real rig's path (its Python tick's kernels and
the controller's entry points) into the same disk cache, and the worker then loads those.

The first run on a machine compiles every kernel once (45-57 s in one process on the 2-core
VMs here; 33-35 s split, 2026-12-25, ``bench/compile.py``): what the operator waits for before the
first trial of a new install, and what CI's test suite starts with. numba writes each cache
entry to a temporary file and renames it into place, so two processes can fill one cache;
a kernel both need is compiled by both (the work lost is the shared part's). The helper is
only a head start: if it cannot start or fails, the worker compiles everything itself."""

from __future__ import annotations

import os
import subprocess
import sys

from ..jit.cache import compiled_already

#: what the helper runs: :func:`exotrial.device.fast_trial.warm_python_tick`, as that module's
#: main (a module of the package, so it runs from any install)
COMMAND = (sys.executable, "-m", "exotrial.device.fast_trial")
#: how long the worker waits, once it is done itself, for a helper still writing its cache
#: entries before it stops it (every kernel the helper compiles the worker has by then too)
FINISH_WAIT_S = 2.0


def _cores() -> int:
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # not on every platform
        return os.cpu_count() or 1


def start() -> subprocess.Popen[bytes] | None:
    """Start the helper if this is a first compile and there is a second core for it; None
    when there is nothing to gain (the kernels are cached, one core) or it cannot start."""
    if compiled_already() or _cores() < 2:
        return None
    try:
        return subprocess.Popen(COMMAND, stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL,
                                stderr=subprocess.DEVNULL)
    except OSError:
        return None


def finish(helper: subprocess.Popen[bytes] | None) -> None:
    """Reap the helper: wait briefly for one still saving, then stop it (its kernels are the
    worker's own by now), so that no process outlives the worker's warm-up."""
    if helper is None:
        return
    try:
        helper.wait(timeout=FINISH_WAIT_S)
    except subprocess.TimeoutExpired:
        helper.kill()
        helper.wait()

