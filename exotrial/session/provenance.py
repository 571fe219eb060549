"""What each trial file and the manifest record about where their numbers came from: the loop's
timing from the recorded periods and the plan's identity (the software's own record is
``exotrial.provenance``)."""

from __future__ import annotations

import numpy as np

from ..device.clock import LATE_FACTOR
from ..protocol import TrialPlan


def loop_timing(period: np.ndarray, dt: float) -> dict:
    """Loop timing statistics of a trial from its recorded periods."""
    if period.size == 0:
        return {"period_median_s": np.nan, "period_p99_s": np.nan, "period_max_s": np.nan,
                "missed_deadlines": 0}
    return {"period_median_s": float(np.median(period)),
            "period_p99_s": float(np.percentile(period, 99)),
            "period_max_s": float(period.max()),
            "missed_deadlines": int(np.count_nonzero(period > LATE_FACTOR * dt))}


def plan_attrs(plan: TrialPlan) -> dict:
    return {"seq": plan.seq, "block": plan.block, "condition": plan.condition.value,
            "index": plan.index, "catch": plan.catch.value if plan.catch else "",
            "dropped": plan.dropped, "coupled": plan.coupled, "task": plan.task}
