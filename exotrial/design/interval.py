"""How sure a plan is: the paper's between-subject spread has a wide interval (six subjects),
and a simulated power has its own (a finite number of studies).

The paper gives R(t_c) as mean ± s.e.m. over n = 6 (§3, Figure 8), so its s.d. is s.e.m. x √6
and, for normally distributed R, (n - 1) s² / σ² is χ² with n - 1 degrees of freedom: the
90 % interval of σ is s √((n-1)/χ²₀.₉₅) to s √((n-1)/χ²₀.₀₅). A design is run at the calibrated
population and at the two spread scales that take its between-subject s.d. of R U→B to those
bounds, so the recommended n comes with the range the paper's own uncertainty allows.
"""

from __future__ import annotations

import math

from statsmodels.stats.proportion import proportion_confint

from ..analysis.study import PAPER

PAPER_N = 6
CONFIDENCE = 0.90
#: the calibrated population's between-subject s.d. of R(t_c) U→B, pp: the median over 200
#: simulated 6-subject studies on seeds 1100001-1101200 (docs/simulation.md, "The population's
#: spread"); a spread scale k multiplies it by about k
CALIBRATED_SD_UB = 33.4
#: a power's 95 % Wilson interval wider than this either side asks for more studies
HALF_WIDTH = 0.1


def paper_sd(pair: str) -> float:
    """The paper's between-subject s.d. of R(t_c) for ``pair`` ("U,B", "U,A"), pp."""
    return PAPER["t_c"][pair][1] * math.sqrt(PAPER_N)


def paper_sd_interval(pair: str, confidence: float = CONFIDENCE) -> tuple[float, float]:
    """The ``confidence`` interval of the paper's σ of R(t_c) for ``pair``, pp (χ², n - 1)."""
    from scipy.stats import chi2

    df, s = PAPER_N - 1, paper_sd(pair)
    tail = (1.0 - confidence) / 2.0
    return (s * math.sqrt(df / chi2.ppf(1.0 - tail, df)), s * math.sqrt(df / chi2.ppf(tail, df)))


def spread_bounds() -> tuple[float, float]:
    """The spread scales whose populations' s.d. of R U→B are the paper's interval's bounds."""
    lo, hi = paper_sd_interval("U,B")
    return round(lo / CALIBRATED_SD_UB, 2), round(hi / CALIBRATED_SD_UB, 2)


def wilson(hits: int, studies: int) -> tuple[float, float]:
    """The 95 % Wilson interval of a power of ``hits`` in ``studies``."""
    lo, hi = proportion_confint(hits, studies, 0.05, method="wilson")
    return float(lo), float(hi)


def studies_for(power: float, half_width: float = HALF_WIDTH) -> int:
    """How many studies put the Wilson interval of ``power`` within ± ``half_width``."""
    k = 10
    while k < 100_000:
        lo, hi = wilson(round(power * k), k)
        if max(power - lo, hi - power) <= half_width:
            return k
        k = math.ceil(k * 1.1)
    return k
