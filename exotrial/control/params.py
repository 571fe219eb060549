"""Physical and controller parameters, with the paper's values and the reasoning for the rest.

Values the paper gives (§2.1, §2.2): I_arm = 0.185 kg·m², I_e^d = 0.035 kg·m², 10:1 cable drive,
20 N·m continuous, 131 072 encoder counts per revolution, IMU at 200 Hz, 4 Hz 4th-order
Butterworth, 1 kHz control. Every other number below is ours; its comment says why.
"""

from __future__ import annotations

from dataclasses import dataclass

from pydantic import BaseModel, ConfigDict, Field


class ExoskeletonFields(BaseModel):
    """The exoskeleton's mechanics: motor, cable drive, torque sensor at port S, arm (Figures 1
    and 3). Shared field declarations of :class:`DriveModel` (what the controller is told) and
    :class:`exotrial.sim.truth.PlantTruth` (what the simulated plant is)."""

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
    imu_rate_hz: float = Field(200.0, gt=0, description="IMU sampling rate (paper: MT9, 200 Hz).")


class DriveModel(ExoskeletonFields):
    """The controller's model of the exoskeleton: the rig file's ``drive:`` section.

    A lab gets these numbers from its drive's data sheet and from commissioning; the controller
    (virtual b̄ = -b_arm, k̄ = -k_arm, §2.2.2), the LQ/Kalman design and the safety's torque
    ceiling are built from them. On the simulated rig the plant's own truth
    (:class:`exotrial.sim.truth.PlantTruth`) defaults to this model but may differ from it."""


class ControllerParams(BaseModel):
    """The controller's own settings (§2.2): rate, virtual inertia, filter, LQ and Kalman."""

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


#: the knee's anatomical range about the hanging posture, rad, and the passive stiffness beyond
#: it, N·m/rad: ours (full extension ~83 deg above hanging, the chair behind at ~69 deg of
#: flexion; a stiff end stop as ligaments and the seat give). The simulated leg has them
#: (sim/plant.py) and the inverse dynamics takes them out (analysis/work.py).
KNEE_EXTENSION_LIMIT, KNEE_FLEXION_LIMIT, K_LIMIT = 1.45, -1.2, 60.0


@dataclass(frozen=True)
class LegParams:
    """A lower leg and foot about the knee as a passive pendulum: what the stability and
    impedance analysis (§4.1) couple to the exoskeleton; each simulated subject draws its own."""

    I_h: float = 0.40  # kg·m²: paper measured ~0.3, literature 0.414-0.437 (§2.3.1, note 3)
    k_grav: float = 10.0  # m·g·l, N·m/rad: 4.4 kg shank+foot, COM 0.23 m below the knee
    b_h: float = 0.25  # passive knee damping, N·m·s/rad
    k_h: float = 0.5  # passive knee stiffness about the hanging posture, N·m/rad
