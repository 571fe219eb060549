"""Shared by bench/safety.py and the test suite: normal swings through the in-loop safety."""

from __future__ import annotations

from exotrial.control.controller import Controller
from exotrial.control.params import ControllerParams, DriveModel
from exotrial.device.safety import Safety, SafetyLimits
from exotrial.device.trial import TrialLoop, TrialSpec
from exotrial.sim import population
from exotrial.sim.rig import SimRig
from exotrial.sim.truth import PlantTruth


def normal_minutes(subjects, ics=(0.0, -0.12, -0.15), with_peaks=False):
    """(trips, simulated minutes[, detector peaks]) over normal trials of simulated subjects."""
    d = PlantTruth()
    ctl = Controller(DriveModel(), ControllerParams())
    trips, seconds = [], 0.0
    peaks = {"energy": 0.0, "osc": 0.0, "imu": 0.0, "torque": 0.0}
    for seed in subjects:
        rig = SimRig(d, population.draw(seed), 1e-3, seed)
        for ic in ics:
            for sprint in (True, False):
                s = Safety(SafetyLimits(), 1e-3)
                loop = TrialLoop(TrialSpec(15.0, True, sprint, ((0.0, ic),), 2.4, 1.0), rig,
                                 ctl, s, 1e-3)
                loop.run_fast()
                peaks["imu"] = max(peaks["imu"], loop.plausibility.peak_imu)
                peaks["torque"] = max(peaks["torque"], loop.plausibility.peak_torque)
                seconds += 15.0
                peaks["energy"] = max(peaks["energy"], s.peak_energy_J)
                peaks["osc"] = max(peaks["osc"], s.peak_osc_Nm)
                if s.tripped:
                    trips.append((seed, ic, sprint, str(s.tripped)))
    return (trips, seconds / 60, peaks) if with_peaks else (trips, seconds / 60)
