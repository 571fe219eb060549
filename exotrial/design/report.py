"""A design's outputs: design.csv (one row per effect and subject count), design.json (the
plan, the table, the model's caveat), power_curve.png and a short design.html."""

from __future__ import annotations

import html
import json
import math
from pathlib import Path

import pandas as pd

from ..analysis.study import PAPER, json_safe
from .effects import ARROW
from .plan import DesignPlan
from .power import subjects_for

TARGET_POWER = 0.8


def paper_spread() -> dict[str, float]:
    """The paper's between-subject s.d. of t_c's R (pp): its s.e.m. × √6 (six subjects)."""
    return {name: PAPER["t_c"][name][1] * math.sqrt(6) for name in ("U,B", "U,A")}


def caveat(plan: DesignPlan, table: pd.DataFrame) -> str:
    """What the answer rests on, printed above the curve."""
    parts = []
    for pair, sd in paper_spread().items():
        rows = table[(table["measure"] == "t_c") & (table["test"] == pair)]
        if len(rows) and rows["between_subject_sd"].notna().any():
            ours = float(rows["between_subject_sd"].mean())
            parts.append(f"t_c {ARROW[pair]}: s.d. {ours:.0f} pp here against {sd:.0f} in the "
                         "paper")
    spread = ("; ".join(parts) + ". ") if parts else ""
    widened = ("" if plan.spread == 1.0 else
               f"Here the personal factors are widened {plan.spread:g}x (--spread-scale). ")
    return ("The simulated population is calibrated against the paper's six subjects (its "
            "means, p-values and catch ratios), not against a sample of people: power here "
            "is the power for people who vary as the model says. Between-subject spread: "
            f"{spread}{widened}A wider population (--spread-scale K > 1 widens each person's "
            "strength, co-contraction, gap gain, sprint timing, lead correction and learning "
            "rate) needs more subjects for the same power.")


def write(plan: DesignPlan, table: pd.DataFrame, out: Path, wall: dict) -> dict:
    out.mkdir(parents=True, exist_ok=True)
    table.to_csv(out / "design.csv", index=False)
    text = caveat(plan, table)
    needed = {e.name: subjects_for(table, e.name, TARGET_POWER) for e in plan.effects}
    doc = {"plan": plan.describe(), "caveat": text, "target_power": TARGET_POWER,
           "subjects_for_target": needed, "paper_between_subject_sd": paper_spread(),
           "table": table.to_dict(orient="records"), "run": wall}
    (out / "design.json").write_text(json.dumps(json_safe(doc), indent=2, allow_nan=False))
    figure(plan, table, out / "power_curve.png", text)
    (out / "design.html").write_text(_html(plan, table, text, needed), encoding="utf-8")
    return doc


def figure(plan: DesignPlan, table: pd.DataFrame, path: Path, text: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7.5, 5.4))
    counts = sorted(plan.subjects)
    step = min((b - a for a, b in zip(counts, counts[1:], strict=False)), default=1)
    m = len(plan.effects)
    for i, e in enumerate(plan.effects):
        t = table[table["effect"] == e.name].sort_values("subjects")
        x = t["subjects"] + 0.06 * step * (i - (m - 1) / 2)  # side by side, bars readable
        # the Wilson bounds, clipped at the point (at 0 or 1 they meet it to rounding)
        ax.errorbar(x, t["power"], yerr=[(t["power"] - t["power_ci_low"]).clip(lower=0),
                                         (t["power_ci_high"] - t["power"]).clip(lower=0)],
                    marker="o", capsize=3, label=e.name)
    ax.axhline(TARGET_POWER, color="0.4", ls="--", lw=1)
    ax.text(counts[0], TARGET_POWER + 0.015, "80 % power", color="0.3", fontsize=8)
    ax.set(xlabel="subjects per study", ylabel=f"power (p < {plan.alpha:g})", ylim=(0, 1.02),
           xticks=counts)
    ax.set_title(f"{plan.protocol_name}: {plan.studies} simulated studies per point "
                 "(95 % intervals)", fontsize=9)
    ax.legend(fontsize=8, loc="lower right")
    fig.text(0.01, 0.995, _wrap(text, 130), fontsize=6.5, va="top", color="0.15")
    fig.tight_layout(rect=(0, 0, 1, 0.86))
    fig.savefig(path, dpi=120)
    plt.close(fig)


def _wrap(text: str, width: int) -> str:
    import textwrap

    return "\n".join(textwrap.wrap(text, width))


def _html(plan: DesignPlan, table: pd.DataFrame, text: str, needed: dict) -> str:
    cols = ["effect", "subjects", "studies", "power", "power_ci_low", "power_ci_high",
            "effect_mean", "effect_sd", "p_median", "between_subject_sd"]
    body = table[cols].to_html(index=False, float_format=lambda v: f"{v:.3g}", na_rep="—")
    lines = "".join(f"<li>{html.escape(k)}: "
                    f"{f'{v} subjects' if v else 'not reached by the counts simulated'}</li>"
                    for k, v in needed.items())
    esc = html.escape
    return (f"<!doctype html><meta charset='utf-8'><title>exotrial-design: "
            f"{esc(plan.protocol_name)}</title><body style='font-family:sans-serif;"
            f"max-width:60em'><h1>Planning a study: {esc(plan.protocol_name)}</h1>"
            f"<p>{plan.studies} simulated studies per subject count "
            f"({', '.join(map(str, plan.subjects))}), {plan.sessions} sessions; power is the "
            f"share of studies with p &lt; {plan.alpha:g}.</p>"
            f"<p><b>Caveat.</b> {esc(text)}</p><img src='power_curve.png' "
            f"alt='power against subjects'><h2>Subjects for {TARGET_POWER:.0%} power</h2>"
            f"<ul>{lines}</ul><h2>Table</h2>{body}</body>")
