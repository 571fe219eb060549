"""The study's work and activation (what the paper's §4.2 and §4.4 ask its next experiments
for): per condition, the exoskeleton's and the muscles' work and torque; per subject, muscle
activation against the negative damping's work, its figure and its report line."""

from __future__ import annotations

import math

import numpy as np
import pandas as pd

from .emg import EMG_COLUMNS
from .stats import analysed, mean_sem, t_test_p
from .work import WORK_COLUMNS

CONDITIONS = ("BASELINE", "CALIBRATION", "ASSIST")
#: the trials whose activation is set against W_nd: every coupled sprint
COUPLED = ("BASELINE", "ASSIST")
#: the fewest trials a subject's line of activation on W_nd is fitted to (two always fit)
MIN_FIT_TRIALS = 3


def work_by_condition(trials: pd.DataFrame) -> dict:
    """Each work, torque and activation column per condition: mean ± s.e.m. over subjects of
    each subject's mean (complete trials, each block's first dropped as everywhere)."""
    a = analysed(trials)
    out: dict = {}
    for col in (*WORK_COLUMNS, "act", "act_flex", "act_ext", "cci"):
        if col not in a:
            continue
        means = a.groupby(["subject", "condition"])[col].mean().unstack("condition")
        unit = WORK_COLUMNS.get(col, EMG_COLUMNS.get(col, ""))
        out[col] = {"unit": unit} | {c: mean_sem(means[c]) for c in CONDITIONS if c in means}
    return out


def _fit(x: np.ndarray, y: np.ndarray) -> dict:
    if len(x) < MIN_FIT_TRIALS or not np.ptp(x) > 0:
        return {"n": int(len(x)), "slope": math.nan, "intercept": math.nan, "r": math.nan}
    slope, intercept = np.polyfit(x, y, 1)
    r = float(np.corrcoef(x, y)[0, 1]) if np.ptp(y) > 0 else math.nan
    return {"n": int(len(x)), "slope": float(slope), "intercept": float(intercept), "r": r}


def activation_vs_work(trials: pd.DataFrame, y: str = "act") -> dict:
    """Per subject, the linear fit of ``y`` (the pair's mean normalised activation) on W_nd
    over its coupled trials; across subjects the slopes' mean ± s.e.m. and their t-test."""
    a = analysed(trials)
    a = a[a["condition"].isin(COUPLED)] if "condition" in a else a
    per: dict = {}
    for subject, g in a.groupby("subject"):
        ok = np.isfinite(g["W_nd"].to_numpy(float)) & np.isfinite(g[y].to_numpy(float))
        per[str(subject)] = _fit(g["W_nd"].to_numpy(float)[ok], g[y].to_numpy(float)[ok]) | {
            "points": [[float(w), float(v)] for w, v in zip(g["W_nd"][ok], g[y][ok],
                                                              strict=True)]}
    slopes = pd.Series({s: v["slope"] for s, v in per.items()}, dtype=float)
    rs = pd.Series({s: v["r"] for s, v in per.items()}, dtype=float)
    return {"y": y, "x": "W_nd", "per_subject": per, "slope": mean_sem(slopes),
            "slope_p": t_test_p(slopes), "r": mean_sem(rs)}


def report_line(avw: dict) -> str:
    """The sentence the report gives, or the one that says why there is none; a figure that
    cannot be had (one subject's s.e.m., its t-test) is said so, never printed as nan."""
    head = "Muscle activation against negative-damping work: "
    s = avw["slope"]
    if not s.get("n"):
        if any(v["points"] for v in avw["per_subject"].values()):
            return head + (f"no subject has the {MIN_FIT_TRIALS} coupled trials of different "
                           "W_nd a fit needs.")
        return head + ("no EMG was recorded (a rig file's lsl.record with a cocontraction "
                       "pair records it; docs/lsl.md).")
    n, p = s["n"], avw["slope_p"]
    spread = f" ± {s['sem']:.4f} (s.e.m.)" if math.isfinite(s["sem"]) else ""
    test = (f"t-test of the slopes against 0: p = {p:.3g}" if math.isfinite(p)
            else "no t-test: it needs 2 or more subjects whose slopes differ")
    r = avw["r"]["mean"]
    within = f"; mean within-subject r = {r:+.2f}" if math.isfinite(r) else ""
    return (f"{head}slope {s['mean']:+.4f}{spread} per J of W_nd, over {n} "
            f"subject{'' if n == 1 else 's'} ({test}){within}.")


def figure(avw: dict, out, save) -> list[str]:
    """Activation against W_nd, each subject's trials and fit (fig15_activation_work)."""
    import matplotlib.pyplot as plt

    per = {k: v for k, v in avw["per_subject"].items() if v["points"]}
    if not per:
        return []
    fig, ax = plt.subplots(figsize=(5.5, 4))
    for i, (subject, v) in enumerate(sorted(per.items())):
        p = np.array(v["points"])
        color = plt.cm.tab10(i % 10)
        ax.plot(p[:, 0], p[:, 1], "o", color=color, ms=4, label=subject)
        if math.isfinite(v["slope"]):
            x = np.linspace(p[:, 0].min(), p[:, 0].max(), 2)
            ax.plot(x, v["intercept"] + v["slope"] * x, "-", color=color, lw=1)
    ax.set_xlabel("negative-damping work W_nd (J)")
    ax.set_ylabel("mean normalised activation (flexor, extensor)")
    ax.set_title("Muscle activation against the negative damping's work", fontsize=9)
    if len(per) <= 12:
        ax.legend(fontsize=6, ncol=2)
    return save(fig, out, "fig15_activation_work")


def work_figure(by: dict, out, save) -> list[str]:
    """The exoskeleton's and the muscles' net work per condition (fig16_work)."""
    import matplotlib.pyplot as plt

    cols = [c for c in ("W_exo", "W_nd", "W_mus") if c in by]
    conds = [c for c in CONDITIONS if any(c in by[col] for col in cols)]
    if not cols or not conds:
        return []
    fig, ax = plt.subplots(figsize=(6, 3.6))
    width = 0.8 / len(cols)
    for j, col in enumerate(cols):
        m = [by[col].get(c, {}).get("mean", math.nan) for c in conds]
        e = [by[col].get(c, {}).get("sem", math.nan) for c in conds]
        ax.bar(np.arange(len(conds)) + j * width, m, width, yerr=e, capsize=3, label=col)
    ax.set_xticks(np.arange(len(conds)) + width * (len(cols) - 1) / 2, conds)
    ax.axhline(0, color="k", lw=0.5)
    ax.set_ylabel("work per trial (J)")
    ax.set_title("Net work: exoskeleton (W_exo), its negative damping (W_nd), muscles (W_mus)",
                 fontsize=8)
    ax.legend(fontsize=7)
    return save(fig, out, "fig16_work")
