"""Controller speed: one step (median), and a 15 s ASSIST trial of controller + rig + subject +
task + safety, the real rig's loop (a Python tick calling the compiled steps) beside the
compiled loop (exotrial.kernel), same run.

Targets (issues 16, 29): step median <= 0.5 us inside compiled code and <= 1.5 us called from
Python (the real-time worker); a 15 s ASSIST trial <= 0.02 s (750x real time).
Run: python bench/controller.py
"""

from __future__ import annotations

import statistics
import time

import numba
import numpy as np

from exotrial.control import controller as kc
from exotrial.control.controller import Controller
from exotrial.control.params import ControllerParams, DriveModel
from exotrial.device.fast_trial import FastTrial, warm
from exotrial.device.safety import Safety, SafetyLimits
from exotrial.device.trial import TrialLoop, TrialSpec
from exotrial.sim import population
from exotrial.sim.rig import SimRig
from exotrial.sim.truth import PlantTruth

ASSIST = TrialSpec(15.0, True, True, ((0.0, -0.14),), 2.4, 1.0)


@numba.njit
def _compiled_steps(control, n):
    s = 0.0
    for k in range(n):
        s += kc.step_alone(control, 0.001 * (k % 100), True, 0.1, 1.0)
    return s


def _median_us(run, n: int, repeats: int = 7) -> float:
    meds = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        run(n)
        meds.append((time.perf_counter() - t0) / n * 1e6)
    return statistics.median(meds)


def step_times_us(n: int = 20000) -> dict[str, float]:
    comp = Controller(DriveModel(), ControllerParams())
    comp.I_c = -0.14

    def run_call(n):
        for k in range(n):
            comp.step(0.001 * (k % 100), 0.1, 1.0)

    arrays = comp.arrays
    _compiled_steps(arrays, 10)
    return {"called from Python (real-time worker, target <= 1.5 us)": _median_us(run_call, n),
            "inside the compiled loop (target <= 0.5 us)": _median_us(
                lambda m: _compiled_steps(arrays, m), 50 * n)}


def trial_times_s(repeats: int = 5) -> dict[str, float]:
    out = {}
    for name, compiled in (("the real rig's Python tick", False), ("compiled", True)):
        times = []
        for _ in range(repeats):
            ctl = Controller(DriveModel(), ControllerParams())
            rig = SimRig(PlantTruth(), population.draw(1), 1e-3, 1)
            loop = TrialLoop(ASSIST, rig, ctl, Safety(SafetyLimits(), 1e-3), 1e-3)
            t0 = time.perf_counter()
            if compiled:  # as the worker runs it: state in, chunks of 1000 ticks, state out
                fast = FastTrial(loop)
                while fast.k < loop.n:
                    fast.run(fast.k + 1000)
                rows = fast.out
            else:
                rows = loop.run_fast()
            times.append(time.perf_counter() - t0)
            assert np.isfinite(rows).all() and loop.safety.tripped is None
        out[name] = min(times)
        if not compiled and repeats > 2:
            repeats = 2  # the plain loop is slow; two runs give its figure
    return out


if __name__ == "__main__":
    print(f"warm-up (load the compiled loop from its cache): {warm():.2f} s")
    for name, us in step_times_us().items():
        print(f"controller step median, {name}: {us:.3f} us")
    for name, s in trial_times_s().items():
        print(f"15 s ASSIST trial, controller + sim rig + subject + task + safety, {name}: "
              f"{s:.4f} s = {15 / s:.0f}x real time (target <= 0.02 s)")
