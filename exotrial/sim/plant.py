"""Mechanics of the simulated rig: motor, cable drive, torque sensor, arm, ankle brace, leg.

Bodies (angles about the knee axis, arm angle θ, 0 = hanging):

* motor rotor reflected to the arm, θ_m, inertia J_m, viscous b_m, driven by τ_m;
* cable drive ``τ_t = k_t (θ_m - θ) + b_t (θ̇_m - θ̇)`` (the actuator/sensor non-collocation);
* output drum J_p rigidly joined through the torque sensor (port S) to the arm I_arm, which has
  damping b_arm and gravity ``k_arm sin θ``; the sensor reads
  ``τ_s = τ_b - b_arm θ̇ - k_arm sin θ - I_arm θ̈`` (torque of the user side on the drive side);
* ankle brace ``τ_b = k_b (θ_h - θ) + b_b (θ̇_h - θ̇)`` to the leg θ_h (port P);
* leg ``I_h θ̈_h = τ_mus - τ_b - b_h θ̇_h - k_h θ_h - k_grav sin θ_h``.

Uncoupled, only the leg moves (the drive is disabled and the brace open). Integration is
semi-implicit (symplectic) Euler, multi-rate: the drive and arm in 4 substeps per 1 ms tick,
stable and energy-neutral for the stiff cable mode (~100 Hz; 2 substeps are not enough), the leg
once per tick with the brace torque averaged over the substeps.
"""

from __future__ import annotations

import math

from ..control.params import LegParams
from .truth import PlantTruth

KNEE_EXTENSION_LIMIT, KNEE_FLEXION_LIMIT, K_LIMIT = 1.45, -1.2, 60.0  # rad, rad, N·m/rad


def leg_passive_torque(lg: LegParams, th_h: float, om_h: float) -> float:
    """The leg's own torque about the knee: damping, stiffness, gravity, anatomical limits."""
    tau = -lg.b_h * om_h - lg.k_h * th_h - lg.k_grav * math.sin(th_h)
    if th_h > KNEE_EXTENSION_LIMIT:  # full extension
        tau -= K_LIMIT * (th_h - KNEE_EXTENSION_LIMIT)
    elif th_h < KNEE_FLEXION_LIMIT:  # the chair behind
        tau -= K_LIMIT * (th_h - KNEE_FLEXION_LIMIT)
    return tau


class Mechanics:
    __slots__ = (
        "dr",
        "leg",
        "coupled",
        "substeps",
        "port_imposed",
        "th_m",
        "om_m",
        "th",
        "om",
        "th_h",
        "om_h",
        "acc",
        "acc_h",
        "tau_s",
        "tau_b",
    )

    def __init__(self, drive: PlantTruth, leg: LegParams, coupled: bool, substeps: int = 4):
        self.dr, self.leg, self.coupled, self.substeps = drive, leg, coupled, substeps
        self.port_imposed = False  # True: θ_h, θ̇_h are set from outside (impedance measurement)
        self.th_m = self.om_m = self.th = self.om = self.th_h = self.om_h = 0.0
        self.acc = self.acc_h = self.tau_s = self.tau_b = 0.0

    def set_state(self, theta: float, omega: float) -> None:
        """Put the leg (and, coupled, the exoskeleton with it) at (θ, θ̇), springs relaxed."""
        self.th_h = self.th = self.th_m = theta
        self.om_h = self.om = self.om_m = omega

    def step(self, tau_m: float, tau_mus: float, dt: float) -> None:
        """Advance by dt with motor torque τ_m (at the arm) and muscle torque held constant."""
        if not self.coupled:
            self._step_leg(tau_mus, dt)
            return
        d, lg = self.dr, self.leg
        h = dt / self.substeps
        # parameters as local floats: attribute look-ups would cost more than the arithmetic
        k_t, b_t, k_b, b_b = d.k_t, d.b_t, d.k_b, d.b_b
        k_arm, b_arm, b_m = d.k_arm, d.b_arm, d.b_m
        inv_J_m, inv_J_out, inv_I_h = 1.0 / d.J_m, 1.0 / (d.J_p + d.I_arm), 1.0 / lg.I_h
        imposed, sin = self.port_imposed, math.sin
        th_m, om_m, th, om = self.th_m, self.om_m, self.th, self.om
        th_h0, om_h0 = self.th_h, self.om_h
        # gravity: sin θ linearised about the start of the tick (θ moves < 0.02 rad in 1 ms;
        # the error, < 2e-4 relative, is far below the integration's own)
        th0, s0, c0 = th, sin(th), math.cos(th)
        # multi-rate: the stiff drive (cable mode ~100 Hz) in substeps, the leg (brace mode
        # ~9 Hz) once per tick; within the tick the brace sees the leg moving at its velocity
        th_h, sum_tau_b = th_h0, 0.0
        for _ in range(self.substeps):
            tau_t = k_t * (th_m - th) + b_t * (om_m - om)
            tau_b = k_b * (th_h - th) + b_b * (om_h0 - om)
            sum_tau_b += tau_b
            grav = k_arm * (s0 + c0 * (th - th0))
            acc_m = (tau_m - tau_t - b_m * om_m) * inv_J_m
            acc = (tau_t + tau_b - b_arm * om - grav) * inv_J_out
            om_m += h * acc_m
            om += h * acc
            th_m += h * om_m
            th += h * om
            th_h += h * om_h0
        if imposed:  # the port moves at the velocity it was given
            om_h, acc_h = om_h0, 0.0
        else:
            leg = leg_passive_torque(lg, th_h0, om_h0)
            acc_h = (tau_mus - sum_tau_b / self.substeps + leg) * inv_I_h
            om_h = om_h0 + dt * acc_h
            th_h = th_h0 + dt * om_h
        self.th_m, self.om_m, self.th, self.om = th_m, om_m, th, om
        self.th_h, self.om_h = th_h, om_h
        self.acc, self.acc_h, self.tau_b = acc, acc_h, tau_b
        self.tau_s = tau_b - b_arm * om - grav - d.I_arm * acc

    def _step_leg(self, tau_mus: float, dt: float) -> None:
        lg = self.leg
        h = dt / self.substeps
        th_h, om_h = self.th_h, self.om_h
        for _ in range(self.substeps):
            acc_h = (tau_mus + leg_passive_torque(lg, th_h, om_h)) / lg.I_h
            om_h += h * acc_h
            th_h += h * om_h
        self.th_h, self.om_h, self.acc_h = th_h, om_h, acc_h
        self.tau_b = self.tau_s = 0.0
