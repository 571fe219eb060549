"""Power per effect and subject count from the studies' statistics: the share of studies with
p < alpha, with its 95 % Wilson interval, and the effect's mean and spread over studies."""

from __future__ import annotations

import math

import numpy as np
import pandas as pd
from statsmodels.stats.proportion import proportion_confint

from .effects import Effect
from .plan import DesignPlan

COLUMNS = ("effect", "measure", "test", "spread", "subjects", "studies", "significant", "power",
           "power_ci_low", "power_ci_high", "effect_mean", "effect_sd", "p_median",
           "between_subject_sd", "alpha")


def power_table(plan: DesignPlan, studies: list[dict]) -> pd.DataFrame:
    """One row per effect and subject count over the finished studies."""
    rows = []
    for e in plan.effects:
        for n in plan.subjects:
            stats = [s["statistics"][e.name] for s in studies if len(s["seeds"]) == n]
            rows.append(_row(e, n, stats, plan.alpha) | {"spread": plan.spread})
    return pd.DataFrame(rows, columns=list(COLUMNS))


def _row(e: Effect, n: int, stats: list[dict], alpha: float) -> dict:
    p = np.array([s["p"] for s in stats], dtype=float)
    # a study whose p is not estimable (too few subjects caught the target) did not detect it
    hits = int(np.count_nonzero(np.nan_to_num(p, nan=1.0) < alpha))
    k = len(stats)
    lo, hi = proportion_confint(hits, k, 0.05, method="wilson") if k else (math.nan, math.nan)
    eff = np.array([s["effect"] for s in stats], dtype=float)
    eff = eff[np.isfinite(eff)]
    sds = [np.std(list(s["per_subject"].values()), ddof=1) for s in stats
           if len(s["per_subject"]) > 1]
    return {"effect": e.name, "measure": e.measure, "test": e.test, "subjects": n,
            "studies": k, "significant": hits, "power": hits / k if k else math.nan,
            "power_ci_low": float(lo), "power_ci_high": float(hi),
            "effect_mean": float(eff.mean()) if len(eff) else math.nan,
            "effect_sd": float(eff.std(ddof=1)) if len(eff) > 1 else math.nan,
            "p_median": float(np.nanmedian(p)) if np.isfinite(p).any() else math.nan,
            "between_subject_sd": float(np.mean(sds)) if sds else math.nan, "alpha": alpha}


def subjects_for(table: pd.DataFrame, effect: str, target: float = 0.8,
                 spread: float = 1.0) -> int | None:
    """The smallest subject count whose power reaches ``target`` at ``spread`` (None: none
    does)."""
    t = table[(table["effect"] == effect) & (table["power"] >= target)
              & (table["spread"] == spread)]
    return int(t["subjects"].min()) if len(t) else None
