"""What a trial's file records beside its samples: how it ended, its plan's numbers, the
loop's timing and where the numbers came from."""

from __future__ import annotations

import numpy as np

from ..channels import Ch
from ..device.messages import TrialEnded
from ..device.trial import TrialSpec
from ..device.trial_timing import loop_timing
from ..protocol import TrialPlan
from ..trips import WORKER_LOST, Outcome, outcome


def worker_lost(n: int, t_end: float, reason: str) -> TrialEnded:
    """How a trial ended whose worker was lost mid-trial (it died or fell silent): what
    arrived is kept, its outcome incomplete."""
    return TrialEnded(n=n, done=False, stop_reason="", difficulty=False, t_end=t_end,
                      fault=reason, fault_code=WORKER_LOST, events=[], fresh={}, sensors={},
                      timing={})


def outcome_of(ended: TrialEnded, difficulty: bool) -> Outcome:
    """The trial's outcome from how it ended and its trip code (trips.outcome)."""
    return outcome(ended.done, difficulty, ended.fault_code)


def trial_attrs(plan: TrialPlan, spec: TrialSpec, data: np.ndarray, ended: TrialEnded, *,
                result: Outcome, fault: str, t_c: float | None, dt: float,
                difficulty: bool) -> dict:
    """The trial file's attributes from the trial as it ran (the session adds who, when and
    how it was clocked)."""
    period = data[:, Ch.period] if len(data) else np.empty(0)
    timing = ended.timing
    return {"outcome": str(result), "planned_duration_s": plan.duration_s,
            "actual_duration_s": len(data) * dt,
            "Omega_ref": spec.Omega_ref, "I_c_profile": np.array(spec.ic_profile),
            "fault": fault, "stop_reason": ended.stop_reason,
            "t_c": np.nan if t_c is None else t_c,
            "rms_window_s": spec.rms_window_s, "dt": dt,
            **loop_timing(period, dt),
            "missed_samples": int(ended.missed_samples),
            "compute_median_s": float(timing.get("compute_median_s", np.nan)),
            "compute_max_s": float(timing.get("compute_max_s", np.nan)),
            "difficulty_reported": bool(difficulty),
            "tau_offset_applied": spec.tau_offset, "imu_bias_applied": spec.imu_bias}


#: what the manifest records of the rig as it came up
CAME_UP = ("drive_identity", "eds", "bus_load", "watchdog", "commissioning", "host", "sensors",
           "sensor_nodes", "bus")


def trial_spec(plan: TrialPlan, rms_window_s: float, Omega_ref: float | None,
               I_c_calibrated: float | None) -> TrialSpec:
    """What the worker runs for ``plan`` with the values the session has set."""
    if plan.task == "sprint" and Omega_ref is None:
        raise RuntimeError("Omega_ref is not set: the preferred-velocity step must run")
    return TrialSpec(plan.duration_s, plan.coupled, plan.task == "sprint",
                     plan.ic_profile(I_c_calibrated),
                     Omega_ref if plan.task == "sprint" and Omega_ref is not None else 0.0,
                     rms_window_s)


def target_warning(plans, results, plan: TrialPlan, next_index: int, Omega_ref: float | None,
                   factor: float) -> str:
    """At the end of the first sprint block: if the subject caught the target in fewer than
    half of its complete trials, the Ω_ref factor may be too high for this person (the
    paper's six caught it in every trial); the warning ("" if none, or not yet)."""
    sprints = [p for p in plans if p.task == "sprint"]
    if not sprints or plan.block != sprints[0].block:
        return ""
    nxt = plans[next_index] if next_index < len(plans) else None
    if nxt is not None and nxt.block == plan.block:
        return ""  # the block is not over yet
    done = [r for r in results if r.plan.block == plan.block
            and r.outcome is Outcome.COMPLETE and r.plan.task == "sprint"]
    caught = sum(r.t_c is not None for r in done)
    if not done or caught >= len(done) / 2:
        return ""
    return (f"the target was caught in {caught} of {len(done)} sprint trials of the first "
            f"block: Omega_ref ({Omega_ref:.2f} rad/s, {factor} x the preferred speed) may be "
            "too high for this subject")


def rig_status(status: dict) -> dict:
    """The rig's state for the log: rounded numbers, the drive's state as it says it."""
    return {k: (round(v, 4) if isinstance(v, float) else v) for k, v in status.items()}
