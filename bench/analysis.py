"""Analysis speed: one 15 s trial, and a 6-subject simulated study of the paper's protocol.

Targets (issue 7): one trial <= 0.5 s; a 6-subject study (about 130 trials) <= 60 s.
Run: python bench/analysis.py   (simulates the study first, in a temporary folder)
"""

from __future__ import annotations

import logging
import tempfile
import time
from pathlib import Path

from exotrial.analysis.figures import all_figures
from exotrial.analysis.measures import load, measure
from exotrial.analysis.report import write_report
from exotrial.analysis.study import analyse, write_tables
from exotrial.cli.run import main as run

ROOT = Path(__file__).resolve().parents[1]

if __name__ == "__main__":
    logging.disable(logging.INFO)
    with tempfile.TemporaryDirectory() as tmp:
        study = Path(tmp) / "study"
        protocol = str(ROOT / "protocols/sprint-inertia-compensation.yaml")
        run(["--subjects", "6", "--protocol", protocol, "--rig", str(ROOT / "rigs/sim.yaml"),
             "--out", str(study)])
        trial = next(study.rglob("trial-*-ASSIST-2.h5"))
        tr = load(trial, "s", "x")
        t0 = time.perf_counter()
        for _ in range(5):
            measure(tr)
        one = (time.perf_counter() - t0) / 5
        t0 = time.perf_counter()
        st = analyse([study])
        out = Path(tmp) / "ana"
        summ = write_tables(st, out)
        write_report(summ, all_figures(st, summ, out), out)
        whole = time.perf_counter() - t0
        print(f"one 15 s trial: {one:.3f} s (target <= 0.5 s)")
        print(f"6-subject study, {len(st.trials)} trials, measures + tables + figures + report: "
              f"{whole:.1f} s (target <= 60 s)")
        tc = summ["measures"]["t_c"]["percentage_variation"]
        parts = [f"R^{k} {v['mean']:+.1f} ± {v['sem']:.1f} %" for k, v in tc.items()]
        print("t_c: " + ", ".join(parts) + "  (paper: U,B +41.7 ± 21.2, U,A +19.0 ± 15.3)")
