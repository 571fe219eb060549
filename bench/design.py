"""exotrial-design's speed (issues 32, 41): the same small design of the paper's protocol on a
local Dask cluster of 1 and of 2 worker processes: sessions per second each, and per core from
the sessions' own time on the workers (target >= 3 per core; each session in the task's own
process, issue 41), the speed-up (target >= 1.8x with 2), whether the two power tables are
equal, the per-study reduction's share of a session's cost (target < 5 %), the compiled
trials' share of a session, and the projected wall time of the default design (--subjects
4,6,8,12,16 --studies 200, with the paper's interval: 3 populations) on this machine.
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
                 "--no-paper-interval", "--out", str(out)])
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


def per_core(out: Path) -> float:
    """Sessions per second per core: the sessions over their own wall time on the workers."""
    recs = [json.loads(f.read_text()) for f in sorted((out / "studies").glob("*.json"))]
    walls = [s["wall_s"] for r in recs for s in r["sessions"]]
    return len(walls) / sum(walls)


def kernel_share() -> tuple[float, float]:
    """One session of the paper's protocol in this process: its wall time and the compiled
    trials' (sim.loop.run) share of it."""
    from exotrial.design.effects import DEFAULT, parse
    from exotrial.design.session_task import simulate_session
    from exotrial.protocol import resolve
    from exotrial.sim import loop

    proto = resolve("protocols", "sprint-inertia-compensation").read_text()
    rig = resolve("rigs", "sim").read_text()
    inner, spent = loop.run, [0.0]

    def timed(*a):
        t = time.perf_counter()
        inner(*a)
        spent[0] += time.perf_counter() - t

    simulate_session(proto, rig, 1, 1.0, parse(DEFAULT))  # loaded, compiled
    loop.run = timed
    t0 = time.perf_counter()
    for seed in range(2, 7):
        simulate_session(proto, rig, seed, 1.0, parse(DEFAULT))
    loop.run = inner
    wall = (time.perf_counter() - t0) / 5
    return wall, spent[0] / 5 / wall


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
        print(f"per core, from the sessions' own time on the workers: 1 worker "
              f"{per_core(Path(d) / 'w1'):.2f}, 2 workers {per_core(Path(d) / 'w2'):.2f} "
              "sessions/s (target >= 3)")
        print(f"speed-up with 2 workers: {rates[2] / rates[1]:.2f}x (target >= 1.8)")
        print(f"power tables equal (1 and 2 workers): {tables[1].equals(tables[2])}")
        per_study, share = reduction_share(Path(d) / "w2")
        print(f"per-study reduction {per_study * 1e3:.0f} ms = {share:.1%} of its sessions' "
              "cost (target < 5 %)")
        wall, share = kernel_share()
        print(f"one session in this process: {wall:.2f} s, of which the compiled trials "
              f"{share:.0%}")
        default = 3 * 200 * (4 + 6 + 8 + 12 + 16)
        print(f"default design ({default} sessions, 3 populations): projected "
              f"{default / rates[2] / 3600:.1f} h on this machine's 2 workers")
