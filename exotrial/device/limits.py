"""The safety's limits: what the rig file, the protocol and the operator may set.

A plain dataclass of its own, so that the command line and the rig file read it without
loading the compiled checks (:mod:`.safety`).
"""

from __future__ import annotations

from dataclasses import dataclass


@dataclass
class SafetyLimits:
    torque_limit: float = 20.0  # N·m
    angle_min: float = -1.0  # rad
    angle_max: float = 1.4  # rad
    velocity_limit: float = 12.0  # rad/s
    energy_window_s: float = 2.0
    energy_budget_J: float = 70.0
    osc_cutoff_hz: float = 6.0
    osc_window_s: float = 0.25
    osc_rms_Nm: float = 2.5
    stale_s: float = 0.1
    stale_torque_Nm: float = 4.0
    hard_margin_rad: float = 1.0  # beyond the knee's range: only a runaway gets there
    # freshness (SENSOR_STALE): the newest value of each sensor may be this old, s. Defaults:
    # 3 control periods for the torque sensor (one lost frame is tolerated, three are not: at
    # 1 kHz the admittance model would integrate a frozen torque for 3 ms, under 0.1 mrad of
    # reference motion), 2.5 IMU periods (200 Hz) for the IMU. The rig file sets them.
    torque_max_age_s: float = 0.003
    imu_max_age_s: float = 0.0125
    # plausibility (SENSOR_IMPLAUSIBLE, device/plausibility.py): low-passed disagreements
    # beyond these bounds for ``plausible_for_s`` trip. Reasoning with the rig file's fields
    # (device/rigfile.py, SensorLimits), which set them.
    imu_disagree_max: float = 4.0  # rad/s²: IMU against the encoder's second difference
    torque_disagree_max: float = 1.5  # N·m: torque sensor against the drive model
    plausible_for_s: float = 0.25
