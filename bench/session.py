"""The paper's protocol for one simulated subject, headless, fast mode.

Target (issue 5): <= 10 s wall; prints the wall time and the size of the data written.
Run: python bench/session.py
"""

from __future__ import annotations

import tempfile
import time
from pathlib import Path

from exotrial.session.setup import new_session

ROOT = Path(__file__).resolve().parents[1]

if __name__ == "__main__":
    with tempfile.TemporaryDirectory() as out:
        r = new_session(ROOT / "protocols/sprint-inertia-compensation.yaml", ROOT / "rigs/sim.yaml",
                        "bench", out, seed=1)
        t0 = time.perf_counter()
        r.run_all()
        wall = time.perf_counter() - t0
        size = sum(f.stat().st_size for f in r.s.store.folder.iterdir())
        simulated = sum(x.plan.duration_s for x in r.results)
        print(f"paper protocol, 1 simulated subject: {len(r.results)} trials, {simulated:.0f} s "
              f"simulated in {wall:.1f} s wall ({simulated / wall:.0f}x real time; target <= 10 s)")
        print(f"data written: {size / 2**20:.1f} MB; calibrated I_c = {r.I_c_calibrated:.3f}")
