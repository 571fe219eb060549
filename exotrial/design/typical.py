"""Is the paper's study a typical draw of the simulated population? (issue 41)

Many simulated 6-subject studies of the paper's protocol, each reduced to the numbers the
paper reports of its own six subjects (§3): the mean R(t_c) of eq. (12) for U→B, U→A and B→A,
the between-subject s.d. of R for U→B and U→A, the condition ANOVA's p, the calibrated
I_c's mean and s.d., and the #11/#10 ratio of Table 1. The paper's value of each should lie
between the 5th and 95th percentiles of the simulated studies'. Every study's subjects also
catch the target in >= 90 % of their sprint trials.

Run: ``python -m exotrial.design.typical --studies 200 --seed 700001`` (a local Dask cluster
of one worker per core; docs/simulation.md, "The population's spread", gives the seeds the
population was calibrated on and the figures).
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from pathlib import Path

import numpy as np

from ..analysis.stats import anova, catch_ratios, percentage_variations
from ..trips import Outcome
from .effects import parse
from .study_task import trials_table

SUBJECTS = 6  # the paper's
#: the paper's values (§3): R(t_c) means and s.e.m. (Figure 8), the s.d. they imply
#: (s.e.m. x sqrt(6)), the ANOVA's p, the calibrated I_c (mean ± s.d., §3.1) and #11/#10
#: (mean ± s.e.m., §3.2.4). B→A is not reported: (1 + U→A)/(1 + U→B) - 1 of the means.
PAPER = {"R_UB_mean": 41.7, "R_UA_mean": 19.0,
         "R_BA_mean": ((1 + 0.190) / (1 + 0.417) - 1) * 100,
         "R_UB_sd": 21.2 * math.sqrt(SUBJECTS), "R_UA_sd": 15.3 * math.sqrt(SUBJECTS),
         "p_condition": 0.007, "I_c_mean": -0.1417, "I_c_sd": 0.0133, "catch_11_10": 0.96}
LABELS = {"R_UB_mean": "mean R(t_c) U→B, %", "R_UA_mean": "mean R(t_c) U→A, %",
          "R_BA_mean": "mean R(t_c) B→A, % (derived)", "R_UB_sd": "s.d. of R U→B, pp",
          "R_UA_sd": "s.d. of R U→A, pp", "p_condition": "condition ANOVA p",
          "I_c_mean": "calibrated I_c mean, kg m²", "I_c_sd": "calibrated I_c s.d., kg m²",
          "catch_11_10": "#11/#10 peak Ω_h ratio"}
#: the measures' columns a study's numbers read beside t_c
EXTRA = ("Omega_h_max", "Omega_h_max_all", "Omega_h_ss", "Omega_h_ss_tc", "Omega_h_ic0")
CAUGHT_MIN = 0.90


def study_numbers(sessions: list[dict]) -> dict:
    """One study's numbers, as the paper reports its own (see the module docstring), and the
    lowest share of sprint trials in which one of its subjects caught the target."""
    t = trials_table(sessions)
    pv = percentage_variations(t, "t_c")
    sd = {k: float(np.std(list(pv[k]["per_subject"].values()), ddof=1)) for k in ("U,B", "U,A")}
    ics = np.array([s["values"].get("I_c_calibrated", math.nan) for s in sessions], float)
    return {"R_UB_mean": pv["U,B"]["mean"], "R_UA_mean": pv["U,A"]["mean"],
            "R_BA_mean": pv["B,A"]["mean"], "R_UB_sd": sd["U,B"], "R_UA_sd": sd["U,A"],
            "p_condition": anova(t, "t_c")["condition"],
            "I_c_mean": float(np.nanmean(ics)), "I_c_sd": float(np.nanstd(ics, ddof=1)),
            "catch_11_10": catch_ratios(t)["ic_off"]["mean"],
            "caught_min": caught_share(t)}


def caught_share(t) -> float:
    """The lowest share, over the study's subjects, of complete sprint trials with a t_c."""
    s = t[(t["outcome"] == Outcome.COMPLETE) & (t["condition"] != "PREFERRED")
          & (t["condition"] != "CALIBRATION") & t["Omega_ref"].gt(0)]
    return float(s.groupby("subject")["t_c"].apply(lambda x: np.isfinite(x).mean()).min())


def verdict(studies: list[dict]) -> list[dict]:
    """Per number: the paper's value, the simulated studies' 5th, 50th and 95th percentiles,
    and whether the paper's lies between the 5th and the 95th."""
    rows = []
    for k, paper in PAPER.items():
        x = np.array([s[k] for s in studies], float)
        x = x[np.isfinite(x)]
        p5, p50, p95 = (np.percentile(x, q) for q in (5, 50, 95))
        rows.append({"number": k, "label": LABELS[k], "paper": paper, "p5": float(p5),
                     "p50": float(p50), "p95": float(p95), "studies": int(len(x)),
                     "inside": bool(p5 <= paper <= p95)})
    return rows


def simulate(studies: int, seed: int, workers: int, spread: float = 1.0,
             protocol: str = "sprint-inertia-compensation", rig: str = "sim") -> list[dict]:
    """``studies`` studies of SUBJECTS consecutive seeds from ``seed``, on a local cluster."""
    from distributed import as_completed

    from ..protocol import resolve
    from .engine import cluster
    from .session_task import simulate_session

    ptext = resolve("protocols", protocol).read_text(encoding="utf-8")
    rtext = resolve("rigs", rig).read_text(encoding="utf-8")
    effects = parse("t_c:U,B")
    seeds = range(seed, seed + studies * SUBJECTS)
    done: dict[int, dict] = {}
    t0 = time.perf_counter()
    with cluster(None, workers) as client:
        futures = [client.submit(simulate_session, ptext, rtext, s, spread, effects, EXTRA,
                                 pure=False) for s in seeds]
        for i, fut in enumerate(as_completed(futures), 1):
            rec = fut.result()
            done[rec["seed"]] = rec
            if i % max(1, len(futures) // 20) == 0:
                rate = i / (time.perf_counter() - t0)
                print(f"typical: {i}/{len(futures)} sessions, {rate:.2f}/s", file=sys.stderr,
                      flush=True)
    return [study_numbers([done[s] for s in range(a, a + SUBJECTS)])
            for a in range(seed, seed + studies * SUBJECTS, SUBJECTS)]


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m exotrial.design.typical",
                                 description=__doc__.split("\n\n")[0])
    ap.add_argument("--studies", type=int, default=200)
    ap.add_argument("--seed", type=int, default=700_001, help="first subject seed")
    ap.add_argument("--workers", type=int, default=0, help="default: one per core")
    ap.add_argument("--spread-scale", type=float, default=1.0)
    ap.add_argument("--out", help="write the studies' numbers and the verdict as JSON here")
    args = ap.parse_args(argv)
    import os

    studies = simulate(args.studies, args.seed, args.workers or os.cpu_count() or 1,
                       args.spread_scale)
    rows = verdict(studies)
    caught = np.array([s["caught_min"] for s in studies])
    print(f"{args.studies} studies of {SUBJECTS} from seed {args.seed}:")
    print(f"{'number':<32} {'paper':>8} {'5th':>8} {'median':>8} {'95th':>8}  inside")
    for r in rows:
        print(f"{r['label']:<32} {r['paper']:>8.4g} {r['p5']:>8.4g} {r['p50']:>8.4g} "
              f"{r['p95']:>8.4g}  {'yes' if r['inside'] else 'NO'}")
    print(f"studies whose every subject caught the target in >= {CAUGHT_MIN:.0%} of sprints: "
          f"{np.mean(caught >= CAUGHT_MIN):.1%} (lowest subject {caught.min():.1%})")
    if args.out:
        Path(args.out).write_text(json.dumps({"seed": args.seed, "studies": studies,
                                              "verdict": rows}, indent=1))
    return 0 if all(r["inside"] for r in rows) and (caught >= CAUGHT_MIN).all() else 1


if __name__ == "__main__":
    sys.exit(main())
