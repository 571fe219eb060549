"""The study graded against the paper: each measure the paper reports, its value, ours, the
target it sets for a simulated study of 6 subjects, and whether ours falls inside.

Targets (issue 15): the paper's mean ± 1 s.e.m. where it gives both; its direction (below 1,
below 0) where it gives only a direction; its range for the calibrated I_c. alpha_E is graded
as the paper shows it (Figure 12(b), per-condition means; eq. 18's zero at ``s = -alpha_E`` is in
the right half-plane when alpha_E < 0, the subjects ahead of the target in steady state), by the
per-subject difference ASSIST − BASELINE. A target whose
measure could not be computed (too few subjects, no catch trials) is graded "n/a", never passed.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import numpy as np


@dataclass
class Grade:
    measure: str
    paper: str
    ours: str
    target: str
    inside: bool | None  # None: not computable from this study
    n: int | None = None  # the subjects the value stands on (None: not a per-subject value)

    def as_dict(self) -> dict:
        return asdict(self)


def _fmt(x: float, f: str = "{:+.1f}") -> str:
    return "—" if x is None or not math.isfinite(x) else f.format(x)


def _inside(x: float, lo: float, hi: float) -> bool | None:
    return None if x is None or not math.isfinite(x) else bool(lo <= x <= hi)


def _below(x: float, limit: float) -> bool | None:
    return None if x is None or not math.isfinite(x) else bool(x < limit)


def grade(summary: dict) -> list[Grade]:
    """Every graded measure of ``summary`` (``analysis.study.summary``), each with the number
    of subjects it stands on."""
    g = _grades(summary)
    pv = {m: d["percentage_variation"] for m, d in summary["measures"].items()}
    alpha = summary.get("alpha_E_paired") or {}
    catch = summary["catch"]
    ics = [v for v in summary["I_c_calibrated"].get("per_subject", {}).values()
           if v is not None]
    counts = [pv["t_c"]["U,B"].get("n"), pv["t_c"]["U,B"].get("n"), pv["t_c"]["U,A"].get("n"),
              pv["t_c"]["B,A"].get("n"), len(ics), len(ics),
              (catch.get("ic_off_whole") or {}).get("n"),
              (catch.get("ic_off_window") or {}).get("n"),
              (catch.get("ic_off_window_tc") or {}).get("n"), pv["f_c_tr"]["U,B"].get("n"),
              pv["f_c_tr"]["B,A"].get("n"),
              min(pv["rms_e_x_ss"]["U,A"].get("n", 0), pv["rms_e_x_ss"]["B,A"].get("n", 0)),
              (alpha.get("B,A") or {}).get("n")]
    for grade_, n in zip(g, counts, strict=True):
        grade_.n = None if n is None else int(n)
    return g


def _grades(summary: dict) -> list[Grade]:
    pv = {m: d["percentage_variation"] for m, d in summary["measures"].items()}
    tc = pv["t_c"]
    ub = tc["U,B"]
    sd = (ub["sem"] * math.sqrt(ub["n"]) if ub.get("n", 0) > 1 and math.isfinite(ub["sem"])
          else math.nan)
    g = [Grade("t_c, BASELINE vs UNCOUPLED (%)", "+41.7 ± 21.2", f"{_fmt(ub['mean'])} ± "
               f"{_fmt(ub['sem'], '{:.1f}')}", "+20.5 to +62.9", _inside(ub["mean"], 20.5, 62.9)),
         Grade("t_c, BASELINE vs UNCOUPLED: between-subject s.d. (pp)", "52 (21.2 × √6)",
               _fmt(sd, "{:.1f}"), "≥ 15", None if not math.isfinite(sd) else sd >= 15),
         Grade("t_c, ASSIST vs UNCOUPLED (%)", "+19.0 ± 15.3", f"{_fmt(tc['U,A']['mean'])} ± "
               f"{_fmt(tc['U,A']['sem'], '{:.1f}')}", "+3.7 to +34.3",
               _inside(tc["U,A"]["mean"], 3.7, 34.3)),
         Grade("t_c, ASSIST vs BASELINE (%)", "< 0 (recovery)", _fmt(tc["B,A"]["mean"]), "< 0",
               _below(tc["B,A"]["mean"], 0.0))]
    ic = summary["I_c_calibrated"]
    vals = [v for v in ic.get("per_subject", {}).values() if v is not None]
    in_range = sum(-0.16 <= v <= -0.11 for v in vals)
    need = max(len(vals) - 1, 1)  # 5 of 6
    g += [Grade("calibrated I_c: subjects within -0.16 to -0.11 (kg m²)", "all 6 in -0.12 to "
                "-0.15", f"{in_range} of {len(vals)}", f"≥ {need} of {len(vals)}",
                None if not vals else in_range >= need),
          Grade("calibrated I_c: mean (kg m²)", "-0.1417 ± 0.0133 (s.d.)",
                _fmt(ic.get("mean", math.nan), "{:.4f}"), "-0.16 to -0.12",
                _inside(ic.get("mean", math.nan), -0.16, -0.12))]
    c = summary["catch"]
    g += [Grade("#11 / #10, peak Ω_h over the whole trial (per-subject mean)", "0.96 ± 0.02",
                _ms(c.get("ic_off_whole")), "0.90 to 1.00",
                _inside(c.get("ic_off_whole", {}).get("mean", math.nan), 0.90, 1.00)),
          Grade("#4, #8: Ω_h(I_c = 0) / steady state [7.5, 15] s", "< 1 (p = 0.034)",
                _ms(c.get("ic_off_window")), "< 1",
                _below(c.get("ic_off_window", {}).get("mean", math.nan), 1.0)),
          Grade("#4, #8: Ω_h(I_c = 0) / steady state [t_c, 15] s", "< 1 (p = 0.034)",
                _ms(c.get("ic_off_window_tc")), "< 1",
                _below(c.get("ic_off_window_tc", {}).get("mean", math.nan), 1.0))]
    f_c, e_x = pv["f_c_tr"], pv["rms_e_x_ss"]
    alpha = summary.get("alpha_E_paired") or {}
    a_by, a_ba = alpha.get("by_condition", {}), alpha.get("B,A", {})
    g += [Grade("f_c, BASELINE vs UNCOUPLED (%)", "lower in BASELINE", _fmt(f_c["U,B"]["mean"]),
                "< 0", _below(f_c["U,B"]["mean"], 0.0)),
          Grade("f_c, ASSIST vs BASELINE (%)", "recovers in ASSIST", _fmt(f_c["B,A"]["mean"]),
                "> 0", _below(-f_c["B,A"]["mean"], 0.0)),
          Grade("steady-state RMS e_x: ASSIST vs UNCOUPLED and BASELINE (%)", "highest in ASSIST",
                f"{_fmt(e_x['U,A']['mean'])}, {_fmt(e_x['B,A']['mean'])}", "both > 0",
                _both_positive(e_x["U,A"]["mean"], e_x["B,A"]["mean"])),
          Grade("alpha_E, ASSIST − BASELINE (1/s, per-subject means)", "right-plane zero in "
                "ASSIST: alpha_E clearly negative, near 0 in BASELINE (§3.2.4, Fig. 12(b), "
                "p = 0.044)", _alpha(a_ba, a_by), "< 0",
                _below(a_ba.get("mean", math.nan), 0.0))]
    return g


def _ms(d: dict | None) -> str:
    if not d or not math.isfinite(d.get("mean", math.nan)):
        return "—"
    return f"{d['mean']:.3f} ± {_fmt(d.get('sem', math.nan), '{:.3f}')} (n={d.get('n', 0)})"


def _alpha(diff: dict, by: dict) -> str:
    if not math.isfinite(diff.get("mean", math.nan)):
        return "—"
    a, b = (by.get(c, {}).get("mean", math.nan) for c in ("ASSIST", "BASELINE"))
    return (f"{diff['mean']:+.3f} ± {_fmt(diff.get('sem', math.nan), '{:.3f}')} "
            f"(ASSIST {_fmt(a, '{:+.3f}')}, BASELINE {_fmt(b, '{:+.3f}')})")


def _both_positive(a: float, b: float) -> bool | None:
    if not (np.isfinite(a) and np.isfinite(b)):
        return None
    return bool(a > 0 and b > 0)


def score(grades: list[Grade], n_subjects: int | None = None) -> str:
    """"k of m targets inside (j not computable)", and ", on s of N subjects" when a graded
    value stands on fewer subjects than the study has."""
    inside = sum(g.inside is True for g in grades)
    na = sum(g.inside is None for g in grades)
    text = f"{inside} of {len(grades)} targets inside" + (f" ({na} not computable)" if na
                                                          else "")
    counted = [g.n for g in grades if g.n is not None and g.inside is not None]
    if n_subjects and counted and min(counted) < n_subjects:
        text += f", on {min(counted)} of {n_subjects} subjects"
    return text


def table(rows: list[dict]) -> str:
    """The grading as plain text, one measure a line: inside / OUTSIDE / n/a, the measure, ours
    and the target (what ``exotrial-analyze`` and ``bench/study.py`` print)."""
    mark = {True: "inside ", False: "OUTSIDE", None: "n/a    "}
    width = max((len(r["measure"]) for r in rows), default=0)
    return "\n".join(f"  {mark[r['inside']]}  {r['measure']:<{width}}  {r['ours']}  "
                     f"(target {r['target']}){_n(r)}" for r in rows)


def _n(row: dict) -> str:
    return "" if row.get("n") is None else f"  n = {row['n']} subjects"
