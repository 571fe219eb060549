"""exotrial-design's speed (issue 32): the same small design on a local Dask cluster of 1 and
of 2 worker processes: sessions per second each, the speed-up (target >= 1.8x with 2), whether
the two power tables are equal, the per-study reduction's share of a session's cost (target
< 5 %), and the projected wall time of the default design (--subjects 4,6,8,12,16
--studies 200) on this machine.
Run: python bench/design.py [STUDIES, default 20] [SUBJECTS, default 4,6]
"""

from __future__ import annotations

import json
import sys
import tempfile
import time
from pathlib import Path

import pandas as pd


def run(out: Path, workers: int, studies: int, subjects: str) -> tuple[float, pd.DataFrame]:
    from exotrial.cli.design import main

    t0 = time.perf_counter()
    code = main(["--subjects", subjects, "--studies", str(studies), "--workers", str(workers),
                 "--out", str(out)])
    assert code == 0, code
    return time.perf_counter() - t0, pd.read_csv(out / "design.csv")


def reduction_share(out: Path) -> tuple[float, float]:
    """The reduction's cost (study_statistics on a finished study's measures, as the worker
    runs it) against the mean session's wall time on the worker."""
    from exotrial.design.effects import DEFAULT, parse
    from exotrial.design.study_task import reduce_study

    recs = [json.loads(f.read_text()) for f in sorted((out / "studies").glob("*.json"))]
    effects = parse(DEFAULT)
    t0 = time.perf_counter()
    for r in recs:
        reduce_study(r["key"], tuple(r["seeds"]), effects, *r["sessions"])
    per_study = (time.perf_counter() - t0) / len(recs)
    sessions = [s["wall_s"] for r in recs for s in r["sessions"]]
    per_session = sum(sessions) / len(sessions)
    n = sum(len(r["seeds"]) for r in recs) / len(recs)
    return per_study, per_study / (n * per_session)


if __name__ == "__main__":
    studies = int(sys.argv[1]) if len(sys.argv) > 1 else 20
    subjects = sys.argv[2] if len(sys.argv) > 2 else "4,6"
    sessions = studies * sum(int(x) for x in subjects.split(","))
    with tempfile.TemporaryDirectory() as d:
        rates, tables = {}, {}
        for w in (1, 2):
            wall, tables[w] = run(Path(d) / f"w{w}", w, studies, subjects)
            rates[w] = sessions / wall
            print(f"{w} worker{'s' if w > 1 else ''}: {sessions} sessions in {wall:.1f} s "
                  f"wall = {rates[w]:.2f} sessions/s (cluster start included)")
        print(f"speed-up with 2 workers: {rates[2] / rates[1]:.2f}x (target >= 1.8)")
        print(f"power tables equal (1 and 2 workers): {tables[1].equals(tables[2])}")
        per_study, share = reduction_share(Path(d) / "w2")
        print(f"per-study reduction {per_study * 1e3:.0f} ms = {share:.1%} of its sessions' "
              "cost (target < 5 %)")
        default = 200 * (4 + 6 + 8 + 12 + 16)
        print(f"default design ({default} sessions): projected {default / rates[2] / 3600:.1f} h "
              f"on this machine's 2 workers")
