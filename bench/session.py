"""The paper's protocol for one simulated subject, headless, simulated time: the compiled loop
beside the real rig's Python tick (the same compiled steps called once per tick), same run.

Target (issue 16): <= 1.5 s wall, HDF5 writing included. Prints the wall time split into the
worker's start (the first one also starts the forkserver), the trials and the writing, and the
size of the data written.
Run: python bench/session.py
"""

from __future__ import annotations

import tempfile
import time
from pathlib import Path

from exotrial.session.setup import new_session
from exotrial.storage import store

ROOT = Path(__file__).resolve().parents[1]


def one_session(out: str, compiled: bool) -> dict:
    r = new_session(ROOT / "protocols/sprint-inertia-compensation.yaml", ROOT / "rigs/sim.yaml",
                    "bench", out, seed=1)
    r.worker_config.compiled = compiled
    writing = [0.0]
    write = store.SessionStore.write_trial

    def timed_write(self, *a, **k):
        t0 = time.perf_counter()
        try:
            return write(self, *a, **k)
        finally:
            writing[0] += time.perf_counter() - t0

    store.SessionStore.write_trial = timed_write
    try:
        t0 = time.perf_counter()
        r.open_device()
        t1 = time.perf_counter()
        r.run_all()
        wall = time.perf_counter() - t0
    finally:
        store.SessionStore.write_trial = write
    size = sum(f.stat().st_size for f in r.s.store.folder.iterdir())
    return {"wall": wall, "start": t1 - t0, "write": writing[0], "trials": len(r.results),
            "simulated": sum(x.plan.duration_s for x in r.results), "MB": size / 2**20,
            "I_c": r.I_c_calibrated}


if __name__ == "__main__":
    with tempfile.TemporaryDirectory() as out:
        for name, compiled in (("compiled", True), ("compiled, second session", True),
                               ("the real rig's Python tick", False)):
            s = one_session(out, compiled)
            run = s["wall"] - s["start"] - s["write"]
            print(f"paper protocol, 1 simulated subject, {name}: {s['trials']} trials, "
                  f"{s['simulated']:.0f} s simulated in {s['wall']:.2f} s wall "
                  f"({s['simulated'] / s['wall']:.0f}x real time; target <= 1.5 s): worker "
                  f"start {s['start']:.2f} s, trials {run:.2f} s, HDF5 writing "
                  f"{s['write']:.2f} s; {s['MB']:.1f} MB; calibrated I_c = {s['I_c']:.3f}")
