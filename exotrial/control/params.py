"""Physical and controller parameters, with the paper's values and the reasoning for the rest.

Values the paper gives (§2.1, §2.2): I_arm = 0.185 kg·m², I_e^d = 0.035 kg·m², 10:1 cable drive,
20 N·m continuous, 131 072 encoder counts per revolution, IMU at 200 Hz, 4 Hz 4th-order
Butterworth, 1 kHz control. Every other number below is ours; its comment says why.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

from pydantic import BaseModel, ConfigDict, Field


class DriveParams(BaseModel):
    """The exoskeleton: motor, cable drive, torque sensor at port S, arm (Figure 1, Figure 3)."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    I_arm: float = Field(0.185, gt=0, description="Arm inertia, kg·m² (paper §2.2.2).")
    b_arm: float = Field(
        0.08, ge=0, description="Arm bearing/ankle-brace slide damping, N·m·s/rad. Not in the "
        "paper; a small value typical of a ball-bearing pivot with a sliding brace.")
    k_arm: float = Field(
        3.0, ge=0, description="Arm gravity 'spring' m·g·l, N·m/rad (paper names k_arm, gives no "
        "value): a 1.5 kg arm with its centre of mass 0.2 m from the knee axis.")
    J_m: float = Field(
        0.015, gt=0, description="Motor rotor inertia reflected through the 10:1 drive, kg·m². "
        "A 1 kW, 2 N·m brushless servo (the paper's class) has about 1.5e-4 kg·m² at the rotor; "
        "×10² at the arm. Below I_e^d, as [25] requires for stability.")
    J_p: float = Field(0.003, gt=0, description="Output drum up to the torque sensor, kg·m².")
    b_m: float = Field(0.02, ge=0, description="Motor viscous friction at the arm, N·m·s/rad.")
    k_t: float = Field(
        6000.0, gt=0, description="Cable-drive stiffness at the arm, N·m/rad: the non-collocation "
        "between actuator and torque sensor. 6000 puts the drive resonance near 100 Hz, "
        "above the 10 Hz range where the paper's second-order model fits (§2.2.1).")
    b_t: float = Field(2.0, ge=0, description="Cable-drive damping, N·m·s/rad.")
    ratio: float = Field(10.0, gt=0, description="Cable-drive ratio (paper: 10:1).")
    torque_limit: float = Field(
        20.0, gt=0, le=20.0, description="Continuous torque at the arm, N·m: the hardware's rating "
        "(paper: 20 N·m) is the ceiling; a rig file may lower it, never raise it.")
    counts_per_rev: int = Field(131072, gt=0, description="Encoder counts (paper).")
    k_b: float = Field(
        400.0, gt=0, description="Ankle-brace coupling stiffness, N·m/rad: soft tissue and strap "
        "compliance, a 6-10 Hz mode with the leg (the compliance §2.2.2 blames for the "
        "high-frequency content of the acceleration).")
    b_b: float = Field(3.0, ge=0, description="Ankle-brace coupling damping, N·m·s/rad.")
    imu_rate_hz: float = Field(200.0, gt=0, description="IMU sampling rate (paper: MT9, 200 Hz).")
    imu_acc_noise: float = Field(
        1.5, ge=0, description="Angular-acceleration noise, rad/s² RMS, from two accelerometer "
        "axes at ~0.3 m (MT9: ~0.01 m/s² noise per axis gives ~0.05; we take 30x for vibration).")
    imu_acc_bias: float = Field(0.05, description="Angular-acceleration bias, rad/s².")
    imu_gyro_noise: float = Field(0.01, ge=0, description="Gyroscope noise, rad/s RMS.")
    torque_noise: float = Field(0.03, ge=0, description="Torque-sensor noise, N·m RMS.")


class ControllerParams(BaseModel):
    """What the controller is told (§2.2); the plant's real values live in DriveParams."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    dt: float = Field(0.001, gt=0, description="Control period, s (paper: 1 kHz).")
    I_e_d: float = Field(0.035, gt=0, description="Virtual inertia, kg·m² (paper).")
    cutoff_hz: float = Field(4.0, gt=0, description="Compensator low-pass cutoff (paper: 4 Hz).")
    filter_order: int = Field(4, ge=1, le=8, description="Butterworth order (paper: 4).")
    # LQ weights (Bryson's rule: 1 / largest acceptable value squared). Not in the paper; they
    # give a ~16 Hz tracking bandwidth, a sixth of the cable resonance, and put the integral
    # pole at 5.6 Hz: with it at 1.6 Hz (ξ_max 1 mrad·s) the slow integral left a residual
    # negative damping of -0.003 N·m·s/rad, a 6 % impedance error at full compensation, 0.3 Hz.
    lq_theta_max: float = Field(0.01, gt=0, description="Acceptable tracking error, rad.")
    lq_omega_max: float = Field(1.0, gt=0, description="Acceptable velocity error, rad/s.")
    lq_xi_max: float = Field(0.0003, gt=0, description="Acceptable integral error, rad·s.")
    lq_u_max: float = Field(2.0, gt=0, description="Torque scale in the LQ cost, N·m.")
    # Kalman weights: unmodelled torque (the cable, the leg) as acceleration noise.
    kf_acc_noise: float = Field(300.0, gt=0, description="Process noise, rad/s² RMS.")


@dataclass(frozen=True)
class LegParams:
    """The simulated subject's lower leg and foot about the knee (a pendulum)."""

    I_h: float = 0.40  # kg·m²: paper measured ~0.3, literature 0.414-0.437 (§2.3.1, note 3)
    k_grav: float = 10.0  # m·g·l, N·m/rad: 4.4 kg shank+foot, COM 0.23 m below the knee
    b_h: float = 0.25  # passive knee damping, N·m·s/rad
    k_h: float = 0.5  # passive knee stiffness about the hanging posture, N·m/rad


@dataclass(frozen=True)
class RigConfig:
    """Everything needed to build a controller and a simulated rig."""

    drive: DriveParams = field(default_factory=DriveParams)
    controller: ControllerParams = field(default_factory=ControllerParams)

    def with_controller(self, **kw: float) -> RigConfig:
        return replace(self, controller=self.controller.model_copy(update=kw))
