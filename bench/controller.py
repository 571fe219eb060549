"""Controller speed: one step (median), and a 15 s trial of controller + rig + subject.

Targets (issue 3): step median <= 5 us; 15 s trial <= 0.15 s (100x real time).
Run: python bench/controller.py
"""

from __future__ import annotations

import statistics
import time

from exotrial.control.controller import Controller
from exotrial.control.params import ControllerParams, DriveModel
from exotrial.device.safety import Safety, SafetyLimits
from exotrial.device.trial import TrialLoop, TrialSpec
from exotrial.sim.rig import SimRig
from exotrial.sim.subject import SubjectParams
from exotrial.sim.truth import PlantTruth


def step_time_us(n: int = 20000, repeats: int = 7) -> float:
    ctl = Controller(DriveModel(), ControllerParams())
    ctl.I_c = -0.14
    meds = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        for k in range(n):
            ctl.step(0.001 * (k % 100), 0.1, 1.0)
        meds.append((time.perf_counter() - t0) / n * 1e6)
    return statistics.median(meds)


def trial_time_s(repeats: int = 3) -> float:
    d = PlantTruth()
    ctl = Controller(DriveModel(), ControllerParams())
    rig = SimRig(d, SubjectParams.draw(1), 1e-3, 1)
    times = []
    for _ in range(repeats):
        loop = TrialLoop(TrialSpec(15.0, True, True, ((0.0, -0.14),), 2.4, 1.0), rig, ctl,
                         Safety(SafetyLimits(), 1e-3), 1e-3)
        t0 = time.perf_counter()
        loop.run_fast()
        times.append(time.perf_counter() - t0)
    return min(times)


if __name__ == "__main__":
    us = step_time_us()
    s = trial_time_s()
    print(f"controller step median: {us:.2f} us (target <= 5 us)")
    print(f"15 s ASSIST trial, controller + sim rig + subject + task + safety: {s:.3f} s "
          f"= {15 / s:.0f}x real time (target <= 0.15 s)")
