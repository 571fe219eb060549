"""Safety: no trip in normal ASSIST swings of the simulated subject over 30 simulated minutes.

Also prints the detectors' peaks (compensator energy over 2 s, oscillation RMS, the sensor
cross-checks' disagreements) against their budgets, so a change of the controller or the
subject shows its margin.
Run: python bench/safety.py
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from bench_safety import normal_minutes  # noqa: E402

from exotrial.device.safety import SafetyLimits  # noqa: E402

if __name__ == "__main__":
    t0 = time.perf_counter()
    trips, minutes, peaks = normal_minutes(subjects=range(1, 21), with_peaks=True)
    print(f"{minutes:.0f} simulated minutes of normal swings (20 subjects, I_c 0/-0.12/-0.15, "
          f"sprint and free swing) in {time.perf_counter() - t0:.0f} s: {len(trips)} trips")
    for t in trips:
        print("  TRIP", t)
    print(f"peak compensator energy in 2 s: {peaks['energy']:.1f} J (budget 70 J); peak "
          f"oscillation RMS: {peaks['osc']:.2f} N·m (limit 2.5)")
    lim = SafetyLimits()
    print(f"peak sensor disagreement (5 Hz low-passed, instantaneous): IMU against encoder "
          f"{peaks['imu']:.2f} rad/s² (bound {lim.imu_disagree_max}); torque sensor against "
          f"the drive model {peaks['torque']:.3f} N·m (bound {lim.torque_disagree_max})")
