"""One simulated session as a cluster task, in the task's own process: the compiled
simulated-time loop on the simulated rig in the Dask worker itself (device/in_process.py), its
trials kept in memory (storage/memory.py) and measured there with the analysis's own
functions; only the per-trial measures are returned. No device worker process is started and
nothing is written, so a worker started any way (a nanny's daemonic process included) runs it.
The trials are those ``exotrial-run`` records for the same seed (tests/test_design.py)."""

from __future__ import annotations

import time

from .effects import Effect, needs

#: the measures' columns a study's reduction reads, beside the effects' own
KEPT = ("subject", "condition", "trial", "catch", "dropped", "outcome", "Omega_ref")


def simulate_session(protocol_text: str, rig_text: str, seed: int, spread: float,
                     effects: tuple[Effect, ...], extra: tuple[str, ...] = ()) -> dict:
    """The session of simulated subject ``seed``: its measured trials (``rows``: the
    columns the effects need, and ``extra`` ones of analysis.measures.COLUMNS), the values
    it set (``values``: Omega_ref, the calibrated I_c, ...) and its wall time on the worker."""
    from ..analysis.study import measure_recorded
    from ..session.setup import memory_session
    from ..storage.memory import MemoryStore

    t0 = time.perf_counter()
    runner = memory_session(protocol_text, rig_text, f"sim{seed}", seed, spread,
                            "exotrial-design")
    try:
        runner.run_all()
    finally:
        runner.close()
    store = runner.s.store
    assert isinstance(store, MemoryStore)
    if not store.recorded:
        raise RuntimeError(f"sim{seed}: the session recorded nothing")
    wanted = needs(effects)
    rows = measure_recorded(f"sim{seed}", "memory", store.recorded, wanted)
    keep = (*KEPT, *sorted(wanted | set(extra)))
    values = {k: v["value"] for k, v in store.manifest["values"].items()}
    return {"seed": seed, "rows": [{k: r[k] for k in keep} for r in rows], "values": values,
            "wall_s": time.perf_counter() - t0}
