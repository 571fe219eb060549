"""Protocol -> schedule: an ordered, immutable list of trial plans.

Each plan says what one trial is: its block, condition, number within the block, planned
duration, the task shown, whether the leg is coupled to the exoskeleton, and I_c as a piecewise
constant function of time with the catch logic included (§2.3.5). The calibrated I_c is a
session value not known yet when the schedule is made; plans refer to it symbolically and
:meth:`TrialPlan.ic_profile` resolves it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal

from .models import (
    AssistBlock,
    BaselineBlock,
    CalibrationBlock,
    CatchType,
    Condition,
    IcOffWindowCatch,
    Protocol,
    UncoupledBlock,
)

Task = Literal["sprint", "free_swing"]


@dataclass(frozen=True)
class IcSegment:
    """I_c from ``t_start_s`` on: 0, a fixed value (kg·m²), or the calibrated session value."""

    t_start_s: float
    source: Literal["zero", "fixed", "calibrated"]
    value_kgm2: float = 0.0


@dataclass(frozen=True)
class TrialPlan:
    seq: int  # 0-based position in the whole schedule
    block: int  # index of the protocol block (-1 for the preferred-velocity step)
    condition: Condition
    index: int  # 1-based number within its block
    duration_s: float
    task: Task
    coupled: bool  # False: leg alone, IMU on the ankle, drive disabled
    ic: tuple[IcSegment, ...]
    catch: CatchType | None = None
    dropped: bool = False  # adaptation trial, dropped from analysis (eq. 11)

    @property
    def needs_calibrated_ic(self) -> bool:
        return any(s.source == "calibrated" for s in self.ic)

    def ic_profile(self, I_c_calibrated: float | None) -> tuple[tuple[float, float], ...]:
        """Resolved I_c(t) as (t_start_s, I_c) pairs; raise if the calibrated value is needed."""
        if self.needs_calibrated_ic and I_c_calibrated is None:
            raise ValueError(f"trial {self.label} needs the calibrated I_c, which is not set yet")
        calibrated = I_c_calibrated if I_c_calibrated is not None else 0.0  # unused if unset
        return tuple(
            (s.t_start_s, {"zero": 0.0, "fixed": s.value_kgm2}.get(s.source, calibrated))
            for s in self.ic
        )

    @property
    def label(self) -> str:
        return f"{self.condition.value} #{self.index}"


def expand(p: Protocol) -> tuple[TrialPlan, ...]:
    """Expand a protocol into its schedule: preferred-velocity step first, then every block."""
    zero = (IcSegment(0.0, "zero"),)
    plans: list[TrialPlan] = [
        TrialPlan(0, -1, Condition.PREFERRED, 1, p.preferred_velocity.duration_s, "free_swing",
                  False, zero)
    ]
    for b, block in enumerate(p.blocks):
        for plan in _block_plans(b, block, p):
            plans.append(_with_seq(plan, len(plans)))
    return tuple(plans)


def _with_seq(plan: TrialPlan, seq: int) -> TrialPlan:
    from dataclasses import replace

    return replace(plan, seq=seq)


def _block_plans(b: int, block, p: Protocol) -> list[TrialPlan]:
    if isinstance(block, CalibrationBlock):
        return _calibration_plans(b, block)
    duration = block.duration_s or p.task.trial_duration_s
    if isinstance(block, UncoupledBlock | BaselineBlock):
        cond = Condition.UNCOUPLED if isinstance(block, UncoupledBlock) else Condition.BASELINE
        return [
            TrialPlan(0, b, cond, i, duration, "sprint", cond is Condition.BASELINE,
                      (IcSegment(0.0, "zero"),), None, block.drop_first and i == 1)
            for i in range(1, block.trials + 1)
        ]
    assert isinstance(block, AssistBlock)
    return [_assist_plan(b, block, i, duration) for i in range(1, block.trials + 1)]


def _assist_plan(b: int, block: AssistBlock, i: int, duration: float) -> TrialPlan:
    on = (IcSegment(0.0, "calibrated") if block.I_c == "calibrated"
          else IcSegment(0.0, "fixed", float(block.I_c)))
    catch = next((c for c in block.catch if c.trial == i), None)
    dropped = block.drop_first and i == 1
    if catch is None:
        return TrialPlan(0, b, Condition.ASSIST, i, duration, "sprint", True, (on,), None, dropped)
    if isinstance(catch, IcOffWindowCatch):
        ic = (on, IcSegment(catch.t_on_s, "zero"), _at(on, catch.t_off_s))
        return TrialPlan(0, b, Condition.ASSIST, i, catch.duration_s, "sprint", True, ic,
                         CatchType.IC_OFF_WINDOW, dropped)
    return TrialPlan(0, b, Condition.ASSIST, i, duration, "sprint", True,
                     (IcSegment(0.0, "zero"),), CatchType.IC_OFF, dropped)


def _at(seg: IcSegment, t: float) -> IcSegment:
    return IcSegment(t, seg.source, seg.value_kgm2)


def calibration_ramp(block: CalibrationBlock) -> tuple[float, ...]:
    """The I_c values of the ramp, start to limit inclusive (each held for dwell_s)."""
    n = math.floor((block.I_c_limit_kgm2 - block.I_c_start_kgm2) / block.I_c_step_kgm2 + 1e-9)
    return tuple(round(block.I_c_start_kgm2 + k * block.I_c_step_kgm2, 9) for k in range(n + 1))


def _calibration_plans(b: int, block: CalibrationBlock) -> list[TrialPlan]:
    ramp = calibration_ramp(block)
    T, dwell = block.trial_duration_s, block.dwell_s
    n_trials = max(1, math.ceil(len(ramp) * dwell / T - 1e-9))
    plans = []
    for j in range(n_trials):
        t0 = j * T
        segs = []
        for k, value in enumerate(ramp):
            start, end = k * dwell, (k + 1) * dwell
            if end <= t0 or start >= t0 + T:
                continue
            segs.append(IcSegment(max(0.0, start - t0), "fixed", value))
        if not segs:  # past the end of the ramp: hold the limit
            segs.append(IcSegment(0.0, "fixed", ramp[-1]))
        plans.append(TrialPlan(0, b, Condition.CALIBRATION, j + 1, T, "free_swing", True,
                               tuple(segs), None, False))
    return plans


def expected_duration_s(p: Protocol, plans: tuple[TrialPlan, ...]) -> float:
    """Wall time of the whole schedule: countdown + trial + rest for every plan."""
    return sum(p.task.countdown_s + plan.duration_s + p.task.rest_s for plan in plans)
