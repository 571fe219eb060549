"""Who and what each statistic stands on: the subjects and trials it counts, and the ones it
left out, named with why ("sim2204: target not caught in 14 of 15 sprint trials: left out of
t_c"), so that a reader never takes five subjects for six.
"""

from __future__ import annotations

import pandas as pd

from .stats import CONDITIONS, analysed


def left_out(trials: pd.DataFrame, measures: tuple[str, ...]) -> list[dict]:
    """For each measure, every subject it leaves out (no value in a condition the paired
    statistics need) or counts on fewer trials (some trials without a value), with why."""
    a = analysed(trials)
    out = []
    for subject, rows in a.groupby("subject", sort=True):
        sprint = rows[rows["condition"].isin(CONDITIONS)]
        for m in measures:
            if m not in sprint:
                continue
            lost = sprint[sprint[m].isna()]
            if lost.empty:
                continue
            empty = [c for c in CONDITIONS if c in set(sprint["condition"])
                     and sprint.loc[sprint["condition"] == c, m].notna().sum() == 0]
            why = _why(m, lost, len(sprint))
            out.append({"subject": str(subject), "measure": m, "trials_without": len(lost),
                        "trials": len(sprint), "conditions_without": empty,
                        "left_out": bool(empty),
                        "text": f"{subject}: {why}: " + (
                            f"left out of {m} ({', '.join(empty)} without a value)" if empty
                            else f"those trials left out of {m}")})
    return out


def _why(measure: str, lost: pd.DataFrame, total: int) -> str:
    reasons = " ".join(lost["missing"].fillna("").astype(str))
    if measure == "t_c" or "zero crossing" in reasons:
        return f"target not caught in {len(lost)} of {total} sprint trials"
    return f"no {measure} in {len(lost)} of {total} trials"


def n_text(n: int, of: int) -> str:
    """``6 subjects`` or ``5 of 6 subjects``."""
    return f"{n} subjects" if n == of else f"{n} of {of} subjects"
