"""Per-subject means, percentage variations, their means and s.e.m., ANOVA (§2.3.4).

* eq. (11): per subject and condition, the mean of a measure over trials 2..N (the block's first,
  adaptation trial dropped). ASSIST catch trials of type ``ic_off`` (#11, I_c = 0 throughout) are
  left out of the ASSIST means — they are not assisted; ``ic_off_window`` trials (#4, #8) stay in,
  their first 15 s being ordinary ASSIST (our reading, written down here).
* eq. (12): ``R^{X,Y}_s = (mean_Y - mean_X)/mean_X × 100`` for (U,B), (B,A), (U,A).
* eq. (13): the mean of R over subjects and its s.e.m. ``S/√N_s``; beside it (ours: the paper
  gives p-values for the ANOVA only) a two-sided one-sample t-test of R against 0, the
  pairwise test a study planner counts (exotrial-design).
* alpha_E, which the paper shows as per-condition means (Figure 12(b)), is compared between
  conditions by per-subject differences (:func:`paired_differences`), not by eq. (12).
* ANOVA: ``measure ~ C(condition) + C(subject) + C(trial)`` on the trials that enter eq. (11),
  type-II sums of squares (statsmodels).
"""

from __future__ import annotations

import math
import warnings

import numpy as np
import pandas as pd
import statsmodels.formula.api as smf
from statsmodels.stats.anova import anova_lm

from ..trips import Outcome

CONDITIONS = ("UNCOUPLED", "BASELINE", "ASSIST")
PAIRS = {"U,B": ("UNCOUPLED", "BASELINE"), "B,A": ("BASELINE", "ASSIST"),
         "U,A": ("UNCOUPLED", "ASSIST")}


def analysed(trials: pd.DataFrame) -> pd.DataFrame:
    """The trials that enter eq. (11): condition blocks, complete, not dropped, not #11-type."""
    t = trials
    keep = (t["condition"].isin(CONDITIONS) & ~t["dropped"].astype(bool)
            & (t["outcome"] == Outcome.COMPLETE) & (t["catch"].fillna("") != "ic_off"))
    return t[keep]


def subject_means(trials: pd.DataFrame, measure: str) -> pd.DataFrame:
    """Eq. (11): subjects × conditions table of means (NaN trials ignored)."""
    a = analysed(trials)
    return a.groupby(["subject", "condition"])[measure].mean().unstack("condition")


def mean_sem(values: pd.Series, per_subject: bool = False) -> dict:
    """Mean over subjects, s.e.m. ``S/√N_s`` and N_s of one value per subject (NaN left out);
    with ``per_subject``, the values too."""
    v = values.dropna()
    out = _mean_sem(v.to_numpy(dtype=float))
    return out | {"per_subject": _per(v)} if per_subject else out


def _pair(means: pd.DataFrame, x: str, y: str, of) -> dict:
    values = (of(means[x], means[y]) if x in means and y in means
              else pd.Series(dtype=float))
    return mean_sem(values, per_subject=True) | {"p": t_test_p(values)}


def t_test_p(values: pd.Series) -> float:
    """Two-sided one-sample t-test of the per-subject values against 0 (for R of eq. (12):
    no change between the two conditions); NaN with fewer than two subjects."""
    from scipy import stats

    v = values.dropna().to_numpy(dtype=float)
    v = v[np.isfinite(v)]
    if len(v) < 2 or not np.ptp(v) > 0:
        return math.nan
    return float(stats.ttest_1samp(v, 0.0).pvalue)


def percentage_variations(trials: pd.DataFrame, measure: str) -> dict:
    """Eqs. (12)-(13): for each pair, per-subject R, their mean, s.e.m. and N_s."""
    means = subject_means(trials, measure)
    return {name: _pair(means, x, y, lambda a, b: (b - a) / a * 100)
            for name, (x, y) in PAIRS.items()}


def paired_differences(trials: pd.DataFrame, measure: str) -> dict:
    """For each pair, the per-subject difference of condition means ``mean_Y - mean_X``, its
    mean over subjects, s.e.m. and N_s, and each condition's mean of subject means.

    For a measure whose reference condition sits near zero, as alpha_E in UNCOUPLED and
    BASELINE (§3.2.4: "nearly zero"), eq. (12)'s ratio divides by noise; the paper shows alpha_E
    as per-condition means (Figure 12(b)), and so do we."""
    means = subject_means(trials, measure)
    out: dict = {name: _pair(means, x, y, lambda a, b: b - a) for name, (x, y) in PAIRS.items()}
    out["by_condition"] = {c: mean_sem(means[c] if c in means else pd.Series(dtype=float))
                           for c in CONDITIONS}
    return out


def anova(trials: pd.DataFrame, measure: str) -> dict:
    """p-values of condition, subject and trial number (NaN where not estimable)."""
    a = analysed(trials)[[measure, "condition", "subject", "trial"]].dropna()
    names = {"condition": "C(condition)", "subject": "C(subject)", "trial": "C(trial)"}
    terms = [k for k, col in (("condition", "condition"), ("subject", "subject"),
                              ("trial", "trial")) if a[col].nunique() > 1]
    if len(a) < 4 or "condition" not in terms:
        return {k: math.nan for k in names}
    formula = f"{measure} ~ " + " + ".join(names[k] for k in terms)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        fit = smf.ols(formula, data=a).fit()
        if fit.df_resid < 1:  # as many parameters as trials (e.g. one demo session)
            return {k: math.nan for k in names}
        try:
            table = anova_lm(fit, typ=2)
        except (ValueError, np.linalg.LinAlgError):  # a rank-deficient design: not estimable
            return {k: math.nan for k in names}
    return {k: (float(table.loc[names[k], "PR(>F)"]) if k in terms else math.nan)
            for k in names}


#: the windows of the catch-trial ratios (Table 1), stated in the report
CATCH_WINDOWS = {
    "ic_off_window": "#4, #8: mean Ω_h with I_c = 0 on [15, 22.5] s over the steady state "
                     "[7.5, 15] s",
    "ic_off_window_tc": "#4, #8: the same over the steady state [t_c, 15] s",
    "ic_off": "#11 / #10: peak Ω_h before 7.5 s",
    "ic_off_whole": "#11 / #10: peak Ω_h over the whole trial",
}


def catch_ratios(trials: pd.DataFrame) -> dict:
    """Table 1's ratios, averaged per subject first (n = subjects, not trials), each for two
    windows (:data:`CATCH_WINDOWS`), so that the result does not hinge on one."""
    t = trials[trials["condition"] == "ASSIST"]
    w = t[t["catch"] == "ic_off_window"]
    out: dict = {"windows": dict(CATCH_WINDOWS)}
    for key, ss in (("ic_off_window", "Omega_h_ss"), ("ic_off_window_tc", "Omega_h_ss_tc")):
        col = w[ss] if ss in w else pd.Series(np.nan, index=w.index)
        per = (w["Omega_h_ic0"] / col).groupby(w["subject"]).mean().dropna()
        out[key] = _mean_sem(per.to_numpy()) | {"per_subject": _per(per)}
    for key, peak in (("ic_off", "Omega_h_max"), ("ic_off_whole", "Omega_h_max_all")):
        per = {}
        for subject, g in t.groupby("subject"):
            r = []
            for _, row in g[g["catch"] == "ic_off"].iterrows():
                prev = g[g["trial"] == row["trial"] - 1]
                if len(prev) and peak in g:
                    r.append(row[peak] / prev[peak].iloc[0])
            r = [x for x in r if np.isfinite(x)]
            if r:
                per[subject] = float(np.mean(r))
        s = pd.Series(per, dtype=float)
        out[key] = _mean_sem(s.to_numpy()) | {"per_subject": _per(s)}
    out["ic_off_window_by_trial"] = {
        int(k): _mean_sem((g["Omega_h_ic0"] / g["Omega_h_ss"]).dropna().to_numpy())
        for k, g in w.groupby("trial")}
    return out


def _per(s: pd.Series) -> dict:
    return {str(k): float(v) for k, v in s.items()}


def _mean_sem(x: np.ndarray) -> dict:
    x = x[np.isfinite(x)]
    n = len(x)
    return {"mean": float(x.mean()) if n else math.nan,
            "sem": float(x.std(ddof=1) / math.sqrt(n)) if n > 1 else math.nan, "n": n}
