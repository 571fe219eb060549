"""What each trial file records of its plan's identity (the loop's timing is
``device.trial_timing.loop_timing``; the software's own record is ``exotrial.provenance``)."""

from __future__ import annotations

from ..protocol import TrialPlan


def plan_attrs(plan: TrialPlan) -> dict:
    return {"seq": plan.seq, "block": plan.block, "condition": plan.condition.value,
            "index": plan.index, "catch": plan.catch.value if plan.catch else "",
            "dropped": plan.dropped, "coupled": plan.coupled, "task": plan.task}
