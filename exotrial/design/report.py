"""A design's outputs: design.csv (one row per effect, spread and subject count), design.json
(the plan, the table, the recommendations and warnings, the caveat), power_curve.png and
design.html, written for the researcher who plans the study."""

from __future__ import annotations

import html
import json
from pathlib import Path

import pandas as pd

from ..analysis.study import json_safe
from .effects import CONDITION, Effect
from .interval import CONFIDENCE, HALF_WIDTH, paper_sd, paper_sd_interval, studies_for
from .plan import DesignPlan
from .power import subjects_for

TARGET_POWER = 0.8
#: what the report's words mean (the paper's §2.3 and §3)
TERMS = {
    "t_c": "the time to zero position error: the seconds from a sprint trial's start until "
           "the subject's cursor first catches the target's (paper §2.3.3)",
    "U, B, A": "the conditions: UNCOUPLED (the leg free of the exoskeleton), BASELINE "
               "(coupled, no inertia compensation) and ASSIST (coupled, the calibrated "
               "inertia compensation I_c on)",
    "R": "a subject's percentage variation of a measure from one condition to another, eq. "
         "(12): 100 (mean in the second - mean in the first) / mean in the first",
}


def test_of(e: Effect) -> str:
    """Which test gives the power of ``e``, in words."""
    if e.test == CONDITION:
        return (f"the ANOVA of {e.measure} with condition, subject and trial as factors "
                "(exotrial-analyze's): the condition term's p")
    a, b = e.test.split(",")
    return (f"a two-sided one-sample t-test of the subjects' R of {e.measure} from {a} to {b} "
            "against 0 (eq. (12))")


def spread_caveat(plan: DesignPlan, table: pd.DataFrame) -> str:
    """The spread caveat in plain words, with the paper's own interval."""
    lo, hi = paper_sd_interval("U,B")
    cal = table[(table["spread"] == plan.spread) & (table["effect"] == "t_c U→B (%)")]
    ours = (f"{cal['between_subject_sd'].mean():.0f} pp in the simulated studies"
            if len(cal) and cal["between_subject_sd"].notna().any() else "")
    reached = ""
    others = sorted(set(table["spread"]) - {plan.spread})
    if others:
        got = [(k, table[(table["spread"] == k) & (table["effect"] == "t_c U→B (%)")][
            "between_subject_sd"].mean()) for k in others]
        reached = (" The spread scales reached an s.d. of " + ", ".join(
            f"{v:.0f} pp at {k:g}" for k, v in got if v == v) + ": widening the personal "
            "factors saturates (each stays within what a person can do), so the upper end "
            "is approached, not reached, and its n is a lower bound.") if got else ""
    return (f"How much people differ decides how many are needed. The paper's six subjects "
            f"differ in R(t_c) U→B by a standard deviation of {paper_sd('U,B'):.0f} pp"
            f"{f' ({ours})' if ours else ''}; from six people that figure is uncertain: "
            f"its {CONFIDENCE:.0%} interval is {lo:.0f} to {hi:.0f} pp. The simulated "
            "population is calibrated so that the paper's study is a typical draw of it "
            "(its means, spreads, p-values, calibrated I_c and catch ratio), not against a "
            "sample of people. Where the table has more than one spread scale, the others "
            "are the populations at the two ends of that interval: if people vary as much as "
            f"the upper end, the larger number of subjects is the one to plan for.{reached}")


def recommendations(plan: DesignPlan, table: pd.DataFrame) -> tuple[list[str], list[str]]:
    """Per effect: the recommended n as a sentence with its range and its power's interval;
    and the warnings (a power interval at the chosen n wider than ± HALF_WIDTH)."""
    spreads = sorted(set(table["spread"]) - {plan.spread})
    out, warn = [], []
    for e in plan.effects:
        n = subjects_for(table, e.name, TARGET_POWER, plan.spread)
        if n is None:
            out.append(f"{e.name}: {TARGET_POWER:.0%} power is not reached by the subject "
                       f"counts simulated ({', '.join(map(str, plan.subjects))}).")
            continue
        row = table[(table["effect"] == e.name) & (table["spread"] == plan.spread)
                    & (table["subjects"] == n)].iloc[0]
        rng = [subjects_for(table, e.name, TARGET_POWER, k) for k in spreads]
        within = ""
        if spreads:
            words = [f"{m} at spread {k:g}" if m else f"more than {max(plan.subjects)} at "
                     f"spread {k:g}" for k, m in zip(spreads, rng, strict=True)]
            within = (f" Across the paper's {CONFIDENCE:.0%} interval of the between-subject "
                      f"spread: {', '.join(words)}.")
        out.append(f"{e.name}: plan for {n} subjects — {row['power']:.0%} power "
                   f"(95 % interval {row['power_ci_low']:.0%}-{row['power_ci_high']:.0%}, "
                   f"{row['studies']} simulated studies).{within}")
        half = max(row["power"] - row["power_ci_low"], row["power_ci_high"] - row["power"])
        if half > HALF_WIDTH:
            warn.append(f"warning: {e.name} at {n} subjects: the power's interval is ± "
                        f"{half:.2f}, wider than ± {HALF_WIDTH:g}: too few studies to be sure "
                        f"of it; --studies {studies_for(float(row['power']))} would narrow "
                        f"it to ± {HALF_WIDTH:g}.")
    return out, warn


def write(plan: DesignPlan, table: pd.DataFrame, out: Path, wall: dict) -> dict:
    out.mkdir(parents=True, exist_ok=True)
    table.to_csv(out / "design.csv", index=False)
    text = spread_caveat(plan, table)
    recs, warns = recommendations(plan, table)
    needed = {e.name: subjects_for(table, e.name, TARGET_POWER, plan.spread)
              for e in plan.effects}
    lo, hi = paper_sd_interval("U,B")
    doc = {"plan": plan.describe(), "caveat": text, "target_power": TARGET_POWER,
           "subjects_for_target": needed, "recommendations": recs, "warnings": warns,
           "paper_between_subject_sd": {p: paper_sd(p) for p in ("U,B", "U,A")},
           "paper_sd_interval_UB": {"confidence": CONFIDENCE, "low": lo, "high": hi},
           "spreads": sorted(set(table["spread"])), "terms": TERMS,
           "tests": {e.name: test_of(e) for e in plan.effects},
           "table": table.to_dict(orient="records"), "run": wall}
    (out / "design.json").write_text(json.dumps(json_safe(doc), indent=2, allow_nan=False))
    figure(plan, table, out / "power_curve.png", needed)
    (out / "design.html").write_text(_html(plan, table, doc), encoding="utf-8")
    return doc


def figure(plan: DesignPlan, table: pd.DataFrame, path: Path, needed: dict) -> None:
    """Power against subjects per effect at the plan's spread (solid, 95 % Wilson bars) and at
    the interval's spreads (dashed); the chosen n of each effect marked with its interval."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7.5, 5.0))
    counts = sorted(plan.subjects)
    step = min((b - a for a, b in zip(counts, counts[1:], strict=False)), default=1)
    m = len(plan.effects)
    for i, e in enumerate(plan.effects):
        off = 0.06 * step * (i - (m - 1) / 2)  # side by side, bars readable
        t = table[(table["effect"] == e.name) & (table["spread"] == plan.spread)]
        t = t.sort_values("subjects")
        line = ax.errorbar(t["subjects"] + off, t["power"],
                           yerr=[(t["power"] - t["power_ci_low"]).clip(lower=0),
                                 (t["power_ci_high"] - t["power"]).clip(lower=0)],
                           marker="o", capsize=3, label=e.name)
        colour = line[0].get_color()
        for k in sorted(set(table["spread"]) - {plan.spread}):
            w = table[(table["effect"] == e.name) & (table["spread"] == k)].sort_values(
                "subjects")
            ax.plot(w["subjects"] + off, w["power"], ls="--", lw=0.8, color=colour)
        n = needed.get(e.name)
        if n:
            r = t[t["subjects"] == n].iloc[0]
            ax.errorbar([n + off], [r["power"]], yerr=[[r["power"] - r["power_ci_low"]],
                                                       [r["power_ci_high"] - r["power"]]],
                        marker="*", ms=14, color=colour, capsize=6, lw=2)
            ax.annotate(f"n = {n}", (n + off, r["power"]), textcoords="offset points",
                        xytext=(6, -14), fontsize=8, color=colour)
    ax.axhline(TARGET_POWER, color="0.4", ls="--", lw=1)
    ax.text(counts[0], TARGET_POWER + 0.015, f"{TARGET_POWER:.0%} power", color="0.3",
            fontsize=8)
    ax.set(xlabel="subjects per study", ylabel=f"power (share of studies with p < "
           f"{plan.alpha:g})", ylim=(0, 1.05), xticks=counts)
    others = sorted(set(table["spread"]) - {plan.spread})
    ax.set_title(f"{plan.protocol_name}: {plan.studies} simulated studies per point, 95 % "
                 f"intervals; star: the chosen n"
                 + (f"; dashed: spread {', '.join(f'{k:g}' for k in others)}" if others
                    else ""), fontsize=8)
    ax.legend(fontsize=8, loc="lower right")
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


#: design.html's columns: the table's names, and the headers a researcher reads
HEADERS = {"effect": "effect", "spread": "spread scale", "subjects": "subjects",
           "studies": "simulated studies", "power": "power", "power_ci_low":
           "power, 95 % interval low", "power_ci_high": "power, 95 % interval high",
           "effect_mean": "mean effect over studies (% for R)",
           "effect_sd": "s.d. of the effect over studies (pp)",
           "p_median": "median p", "between_subject_sd": "between-subject s.d. of R (pp)"}


def _html(plan: DesignPlan, table: pd.DataFrame, doc: dict) -> str:
    esc = html.escape
    body = table[list(HEADERS)].rename(columns=HEADERS).to_html(
        index=False, float_format=lambda v: f"{v:.3g}", na_rep="—")
    terms = "".join(f"<dt>{esc(k)}</dt><dd>{esc(v)}</dd>" for k, v in TERMS.items())
    tests = "".join(f"<li><b>{esc(k)}</b>: {esc(v)}</li>" for k, v in doc["tests"].items())
    recs = "".join(f"<li>{esc(r)}</li>" for r in doc["recommendations"])
    warns = "".join(f"<p style='color:#a00'>{esc(w)}</p>" for w in doc["warnings"])
    return (f"<!doctype html><meta charset='utf-8'><title>exotrial-design: "
            f"{esc(plan.protocol_name)}</title><body style='font-family:sans-serif;"
            f"max-width:60em'><h1>Planning a study: {esc(plan.protocol_name)}</h1>"
            f"<p>{plan.studies} simulated studies per subject count "
            f"({', '.join(map(str, plan.subjects))}) and spread scale "
            f"({', '.join(f'{k:g}' for k in doc['spreads'])}). Power is the share of "
            f"simulated studies whose test gives p &lt; {plan.alpha:g}.</p>"
            f"<h2>Recommendation</h2><ul>{recs}</ul>{warns}"
            f"<h2>How sure this is</h2><p>{esc(doc['caveat'])}</p>"
            f"<img src='power_curve.png' alt='power against subjects'>"
            f"<h2>What the words mean</h2><dl>{terms}</dl><h2>Which test gives each power"
            f"</h2><ul>{tests}</ul><h2>Table</h2>{body}</body>")
