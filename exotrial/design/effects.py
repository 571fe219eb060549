"""The effects a design tests, and one study's statistics for them, computed by the analysis's
own functions (analysis.stats: eqs. (11)-(13) and the ANOVA), never a second implementation."""

from __future__ import annotations

import math
from dataclasses import dataclass

import pandas as pd

from ..analysis.stats import PAIRS, anova, percentage_variations
from ..analysis.study import MEASURES

ARROW = {"U,B": "U→B", "U,A": "U→A", "B,A": "B→A"}
CONDITION = "condition"
#: the paper's: t_c's percentage variations (U→B +41.7 %, U→A +19.0 %) and the condition's
#: ANOVA (p = 0.007), §3.2.1
DEFAULT = "t_c:U,B t_c:U,A t_c:B,A t_c:condition"


@dataclass(frozen=True)
class Effect:
    """``measure`` (a column of analysis.measures) and ``test``: a pair of conditions (eq. (12),
    its per-subject R tested against 0) or ``condition`` (the ANOVA's condition term)."""

    measure: str
    test: str

    @property
    def name(self) -> str:
        if self.test == CONDITION:
            return f"{self.measure} condition (ANOVA)"
        return f"{self.measure} {ARROW[self.test]} (%)"


def parse(text: str) -> tuple[Effect, ...]:
    """``"t_c:U,B t_c:condition"`` (spaces or semicolons between) into effects; ValueError with
    what is accepted when an item is not one."""
    out = []
    for item in text.replace(";", " ").split():
        measure, _, test = item.partition(":")
        if measure not in MEASURES:
            raise ValueError(f"effect {item!r}: unknown measure {measure!r} (one of "
                             f"{', '.join(MEASURES)})")
        if test not in PAIRS and test != CONDITION:
            raise ValueError(f"effect {item!r}: unknown test {test!r} (one of "
                             f"{', '.join(PAIRS)} or {CONDITION})")
        out.append(Effect(measure, test))
    if not out:
        raise ValueError("no effect given (e.g. --effects 't_c:U,A t_c:condition')")
    return tuple(dict.fromkeys(out))


def needs(effects: tuple[Effect, ...]) -> frozenset[str]:
    """The per-trial measures the effects need (measures.measure skips the others)."""
    return frozenset(e.measure for e in effects)


def study_statistics(trials: pd.DataFrame, effects: tuple[Effect, ...]) -> dict[str, dict]:
    """Per effect: ``p``, ``effect`` (the mean over subjects of R, %, for a pair; NaN for the
    ANOVA), ``n`` subjects and the per-subject values, as exotrial-analyze computes them."""
    out: dict[str, dict] = {}
    by_measure = {}
    for e in effects:
        if e.measure not in by_measure:
            by_measure[e.measure] = (percentage_variations(trials, e.measure),
                                     anova(trials, e.measure))
        pv, an = by_measure[e.measure]
        if e.test == CONDITION:
            n = int(trials.loc[trials[e.measure].notna(), "subject"].nunique())
            out[e.name] = {"p": an["condition"], "effect": math.nan, "n": n,
                           "per_subject": {}}
        else:
            r = pv[e.test]
            out[e.name] = {"p": r["p"], "effect": r["mean"], "n": r["n"],
                           "per_subject": r["per_subject"]}
    return out
