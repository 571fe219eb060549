"""A trial's timing on the worker: its periods, late and skipped ones, and compute times."""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass, field

import numpy as np

from .clock import LATE_FACTOR


def loop_timing(period: np.ndarray, dt: float) -> dict:
    """Loop timing statistics from a trial's periods: the worker's own (TrialTiming.stats) and
    the session's, from the recorded ``period`` channel (NaN when there is none)."""
    if period.size == 0:
        return {"period_median_s": np.nan, "period_p99_s": np.nan, "period_max_s": np.nan,
                "missed_deadlines": 0}
    return {"period_median_s": float(np.median(period)),
            "period_p99_s": float(np.percentile(period, 99)),
            "period_max_s": float(period.max()),
            "missed_deadlines": int(np.count_nonzero(period > LATE_FACTOR * dt))}


@dataclass
class TrialTiming:
    periods: deque = field(default_factory=lambda: deque(maxlen=1000))
    late: int = 0
    #: periods skipped after a stall (clock.next_deadline): never run late, back to back
    skipped: int = 0
    compute: list = field(default_factory=list)
    #: can_sim: each tick's compute less the simulated drive's own work, which ran in this
    #: thread (the in-process link) and on a real rig runs on the drive's processor
    host: list = field(default_factory=list)

    def stats(self, all_periods: list[float], dt: float) -> dict:
        p = np.array(all_periods) if all_periods else np.array([dt])  # none timed: nominal
        out = {**loop_timing(p, dt), "skipped_periods": self.skipped}
        for name, values in (("compute", self.compute), ("host_compute", self.host)):
            c = np.array(values) if values else np.array([0.0])
            out.update({f"{name}_median_s": float(np.median(c)),
                        f"{name}_p99_s": float(np.percentile(c, 99)),
                        f"{name}_max_s": float(c.max())})
        return out

    def note(self, period: float, dt: float) -> int:
        """A real-time period, kept among the last 1000; how many of those were late (more
        than LATE_FACTOR periods)."""
        if len(self.periods) == self.periods.maxlen and self.periods[0] > LATE_FACTOR * dt:
            self.late -= 1
        self.periods.append(period)
        self.late += period > LATE_FACTOR * dt
        return self.late
