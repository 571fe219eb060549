"""A simulated study on the paper's protocol, serial and across cores (issue 16).

Prints, for N subjects (default 6): the simulation's wall time with --jobs 1 and --jobs J
(default: the number of cores), the analysis's with each, the study graded against the paper
(issue 15's table), and whether the parallel results equal the serial ones; with a third
argument M, M more subjects simulated with --jobs J only.
Targets (issue 16): 6 subjects simulated and analysed <= 10 s on 2 cores; 100 subjects
simulated <= 2 minutes.
Run: python bench/study.py [N] [J] [M]   (the issue's figures: python bench/study.py 6 2 100)
"""

from __future__ import annotations

import io
import json
import os
import sys
import tempfile
import time
from contextlib import redirect_stdout
from pathlib import Path

import pandas as pd

from exotrial.analysis import grading
from exotrial.cli.analyze import main as analyze
from exotrial.cli.run import main as run

ROOT = Path(__file__).resolve().parents[1]


def timed(fn, argv):
    t0 = time.perf_counter()
    with redirect_stdout(io.StringIO()):
        code = fn(argv)
    assert code == 0, (fn, argv, code)
    return time.perf_counter() - t0


if __name__ == "__main__":
    n = int(sys.argv[1]) if len(sys.argv) > 1 else 6
    jobs = int(sys.argv[2]) if len(sys.argv) > 2 else (os.cpu_count() or 1)
    proto = str(ROOT / "protocols/sprint-inertia-compensation.yaml")
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        out = {}
        for j in (1, jobs):
            sim = timed(run, ["--subjects", str(n), "--jobs", str(j), "--protocol", proto,
                              "--out", str(tmp / f"s{j}"), "--seed", "101"])
            ana = timed(analyze, [str(tmp / f"s{j}"), "--out", str(tmp / f"a{j}"), "--jobs",
                                  str(j)])
            out[j] = pd.read_csv(tmp / f"a{j}" / "trials.csv")
            print(f"{n} subjects, --jobs {j}: simulated in {sim:.1f} s, analysed in {ana:.1f} s, "
                  f"total {sim + ana:.1f} s wall (target <= 10 s for 6 on 2 cores)")
        summary = json.loads((tmp / "a1" / "summary.json").read_text())
        print(f"graded against the paper (issue 15): {summary['grading']['score']}")
        print(grading.table(summary["grading"]["rows"]))
        cols = [c for c in out[1].columns if c != "session"]
        same = out[1][cols].equals(out[jobs][cols])
        print(f"parallel trials table equals the serial one: {same}")
        if len(sys.argv) > 3:
            m = int(sys.argv[3])
            sim = timed(run, ["--subjects", str(m), "--jobs", str(jobs), "--protocol", proto,
                              "--out", str(tmp / "many"), "--seed", "1001"])
            size = sum(f.stat().st_size for f in (tmp / "many").rglob("*") if f.is_file())
            print(f"{m} subjects, --jobs {jobs}: simulated in {sim:.1f} s wall "
                  f"({sim / m:.2f} s per subject; target <= 120 s for 100), "
                  f"{size / 2**30:.2f} GB written")
