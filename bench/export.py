"""Export time for the paper's session (one simulated subject, paper protocol).

Target (issue 17): NWB under 3 s. Prints each format's wall time and file size, and the time
to read the session through ``exotrial.read_session`` (which every export includes).
Run: python bench/export.py
"""

from __future__ import annotations

import tempfile
import time
from pathlib import Path

from exotrial.export import export_session
from exotrial.session.setup import new_session
from exotrial.storage import read_session

ROOT = Path(__file__).resolve().parents[1]


def size(p: Path) -> int:
    return sum(f.stat().st_size for f in p.rglob("*")) if p.is_dir() else p.stat().st_size


if __name__ == "__main__":
    with tempfile.TemporaryDirectory() as tmp:
        r = new_session(ROOT / "protocols/sprint-inertia-compensation.yaml",
                        ROOT / "rigs/sim.yaml", "bench", Path(tmp) / "data", seed=1)
        r.run_all()
        folder = r.s.store.folder
        t0 = time.perf_counter()
        rs = read_session(folder)
        n = sum(st.usable for st in rs.trials)
        samples = sum(len(st.trial.arrays["t"]) for st in rs.trials if st.trial)
        print(f"paper session: {n} trials, {samples} samples; read_session "
              f"{time.perf_counter() - t0:.2f} s")
        for fmt, target in (("nwb", 3.0), ("mat", None), ("csv", None)):
            t0 = time.perf_counter()
            path = export_session(read_session(folder), fmt, Path(tmp) / "out")
            wall = time.perf_counter() - t0
            goal = f" (target < {target:.0f} s)" if target else ""
            print(f"{fmt}: {wall:.2f} s{goal}, {size(path) / 2**20:.1f} MB")
