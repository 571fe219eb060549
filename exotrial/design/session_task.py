"""One simulated session as a cluster task: run headless in the worker (the compiled
simulated-time loop in the session's own device worker process, as exotrial-run does),
measured there with the analysis's own functions, and only its per-trial measures returned:
no sample leaves the worker. The session folder is a temporary one, removed after."""

from __future__ import annotations

import multiprocessing
import os
import shutil
import tempfile
import time
from pathlib import Path

from .effects import Effect, needs

#: what a remote Dask worker needs so that a session can start its device worker process
DAEMON_HINT = ("each simulated session starts its own device worker process, which a daemonic "
               "Dask worker may not: start the workers with "
               "DASK_DISTRIBUTED__WORKER__DAEMON=False (or `dask worker --no-nanny`)")


def simulate_session(protocol_text: str, rig_text: str, seed: int, spread: float,
                     effects: tuple[Effect, ...]) -> dict:
    """The session of simulated subject ``seed``: its measured trials (``rows``) and its
    wall time on the worker."""
    if multiprocessing.current_process().daemon:
        raise RuntimeError(DAEMON_HINT)
    from ..analysis.study import measure_session
    from ..session.setup import bring_up, new_session

    t0 = time.perf_counter()
    scratch = scratch_dir()
    sweep(scratch)
    with tempfile.TemporaryDirectory(prefix=f"{PREFIX}{os.getpid()}-", dir=scratch) as d:
        protocol, rig = Path(d) / "protocol.yaml", Path(d) / "rig.yaml"
        protocol.write_text(protocol_text, encoding="utf-8")
        rig.write_text(rig_text, encoding="utf-8")
        runner = new_session(protocol, rig, f"sim{seed}", Path(d) / "sessions", seed,
                             "exotrial-design", "fast", spread)
        bring_up(runner)
        try:
            runner.run_all()
        finally:
            runner.close()
        part = measure_session(runner.s.store.folder, needs=needs(effects))
    if part.session is None:
        raise RuntimeError(f"sim{seed}: the session recorded nothing: {part.skipped}")
    keep = ("subject", "condition", "trial", "catch", "dropped", "outcome", "Omega_ref",
            *sorted(needs(effects)))
    return {"seed": seed, "rows": [{k: r[k] for k in keep} for r in part.rows],
            "wall_s": time.perf_counter() - t0}


PREFIX = "exotrial-design-"


def sweep(scratch: str | None) -> list[str]:
    """Remove the scratch folders of processes that no longer run (a worker killed mid-session
    never removed its own): on a RAM disk they would hold memory until the machine restarts."""
    removed: list[str] = []
    base = scratch or tempfile.gettempdir()
    try:
        names = [n for n in os.listdir(base) if n.startswith(PREFIX)]
    except OSError:
        return removed
    for name in names:
        pid = name[len(PREFIX):].split("-", 1)[0]
        if not pid.isdigit() or _alive(int(pid)):
            continue
        shutil.rmtree(os.path.join(base, name), ignore_errors=True)
        removed.append(name)
    return removed


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # another user's process
        return True
    return True


def scratch_dir() -> str | None:
    """Where a session's scratch folder goes: a RAM disk where there is one with room (a
    session's uncompressed trials are ~50 MB, written durably then read back once: on this
    machine 0.2-0.6 s of a ~2 s session saved), else the system's temporary folder."""
    shm = "/dev/shm"
    try:
        if shutil.disk_usage(shm).free > 2**30:
            return shm
    except OSError:
        pass
    return None
