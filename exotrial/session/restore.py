"""Resume: the values an interrupted session had set and where its schedule stood, from its
manifest (and, where a crash lost a value a written trial sets, from that trial's file)."""

from __future__ import annotations

from typing import Protocol

import numpy as np

from ..device.trial import CHANNELS
from ..protocol import Condition, TrialPlan
from ..trips import Outcome
from .model import Session
from .states import State


class Resumable(Protocol):
    """What a resume reads and sets of the runner."""

    s: Session
    state: State
    next_index: int
    Omega_ref: float | None
    I_c_calibrated: float | None
    sensor_zero: tuple[float, float] | None

    def still_required(self, condition: Condition) -> bool: ...

    def set_omega_ref(self, plan: TrialPlan, data: np.ndarray) -> None: ...

    def set_ic(self, value: float, plan: TrialPlan, t: float, why: str) -> None: ...


def restore_values(runner: Resumable) -> None:
    """The runner's values and next trial from its session's manifest."""
    s = runner.s
    m = s.store.manifest
    v = m.get("values", {})
    runner.Omega_ref = v.get("Omega_ref", {}).get("value")
    runner.I_c_calibrated = v.get("I_c_calibrated", {}).get("value")
    if "tau_offset" in v and "imu_bias" in v:
        runner.sensor_zero = (v["tau_offset"]["value"], v["imu_bias"]["value"])
    done = [t["seq"] for t in m.get("trials", [])]
    recover_values(runner, m)
    if done:
        last = s.plans[max(done)]
        runner.next_index = max(done) + 1
        if last.condition is Condition.CALIBRATION and runner.I_c_calibrated is not None:
            runner.next_index = next((p.seq for p in s.plans[runner.next_index:]
                                      if p.condition is not Condition.CALIBRATION),
                                     len(s.plans))
    complete = {t["seq"] for t in m.get("trials", []) if t.get("outcome") == Outcome.COMPLETE}
    needed = [p.seq for p in s.plans
              if runner.still_required(p.condition) and p.seq not in complete]
    if needed and needed[0] < runner.next_index:  # a required trial never completed
        runner.next_index = needed[0]
    if runner.next_index >= len(s.plans):
        runner.state = State.DONE


def recover_values(runner: Resumable, m: dict) -> None:
    """A crash right after a trial was written may have lost the value it set: redo it."""
    from ..storage import read_trial

    s = runner.s
    for t in m.get("trials", []):
        plan = s.plans[int(t["seq"])]
        if t.get("outcome") != Outcome.COMPLETE:
            continue
        if plan.condition is Condition.PREFERRED and runner.Omega_ref is None:
            ch = read_trial(s.store.folder / t["file"]).arrays
            runner.set_omega_ref(plan, np.column_stack([ch[n] for n, _ in CHANNELS]))
        if plan.condition is Condition.CALIBRATION and runner.I_c_calibrated is None:
            rec = read_trial(s.store.folder / t["file"])
            attrs, ch = rec.attrs, rec.arrays
            if attrs.get("difficulty_reported"):
                runner.set_ic(float(ch["I_c"][-1]), plan, float(ch["t"][-1]),
                              "subject reported difficulty (recovered on resume)")
