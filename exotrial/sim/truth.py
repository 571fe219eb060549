"""The simulated plant's truth: what the simulated exoskeleton, brace and sensors really are.

The controller is built from the rig file's model (:class:`~exotrial.control.params.DriveModel`);
the simulated plant runs on this. Without a ``sim: truth:`` section in the rig file the truth is
the model (plus the brace and the sensor noise, which only the simulated world has), so the two
agree; a rig file may make them differ, the way a real rig differs from its data sheet.
"""

from __future__ import annotations

from pydantic import Field

from ..control.params import DriveModel, ExoskeletonFields


class PlantTruth(ExoskeletonFields):
    """The simulated exoskeleton's mechanics, its ankle brace to the leg, and its sensors."""

    k_b: float = Field(
        400.0, gt=0, description="Ankle-brace coupling stiffness, N·m/rad: soft tissue and strap "
        "compliance, a 6-10 Hz mode with the leg (the compliance §2.2.2 blames for the "
        "high-frequency content of the acceleration).")
    b_b: float = Field(3.0, ge=0, description="Ankle-brace coupling damping, N·m·s/rad.")
    imu_acc_noise: float = Field(
        1.5, ge=0, description="Angular-acceleration noise, rad/s² RMS, from two accelerometer "
        "axes at ~0.3 m (MT9: ~0.01 m/s² noise per axis gives ~0.05; we take 30x for vibration).")
    imu_acc_bias: float = Field(0.05, description="Angular-acceleration bias, rad/s².")
    imu_gyro_noise: float = Field(0.01, ge=0, description="Gyroscope noise, rad/s RMS.")
    torque_noise: float = Field(0.03, ge=0, description="Torque-sensor noise, N·m RMS.")
    imu_radius_m: float = Field(
        0.30, gt=0, description="The IMU's distance from the knee axis, m (two-axis IMU; the "
        "paper's MT9 sits on the arm, its radius not given: 0.3 m, near the ankle brace).")
    imu_mount_deg: float = Field(0.0, description="The IMU's axes turned from (tangential, "
                                 "radial) by this angle, degrees.")
    # wiring: sign and scale of each sensor as the host receives it (1: right; -1: reversed,
    # e.g. a swapped encoder channel; 1.2: a wrong scale). Commissioning must catch them.
    encoder_gain: float = Field(1.0, description="Encoder sign and scale as wired.")
    imu_gain: float = Field(1.0, description="IMU angular acceleration sign and scale.")
    torque_gain: float = Field(1.0, description="Torque-sensor sign and scale as wired.")

    @classmethod
    def from_model(cls, model: DriveModel | None = None, **overrides: float) -> PlantTruth:
        """The truth that equals ``model`` (default: the default model), with ``overrides``."""
        values = (model or DriveModel()).model_dump()
        values.update(overrides)
        return cls(**values)
