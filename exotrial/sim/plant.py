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
from enum import auto

import numpy as np

from ..control.params import K_LIMIT, KNEE_EXTENSION_LIMIT, KNEE_FLEXION_LIMIT, LegParams
from ..jit.compiler import njit
from ..jit.layout import Layout, array, field
from .truth import PlantTruth


class Mech(Layout):
    """The mechanics' state: the bodies' parameters (set per trial), then their motion."""

    k_t = auto()
    b_t = auto()
    k_b = auto()
    b_b = auto()
    k_arm = auto()
    b_arm = auto()
    b_m = auto()
    J_m = auto()
    J_out = auto()  # J_p + I_arm
    I_arm = auto()
    I_h = auto()
    b_h = auto()
    k_h = auto()
    k_grav = auto()
    coupled = auto()
    substeps = auto()
    port_imposed = auto()  # θ_h, θ̇_h are set from outside (impedance measurement)
    th_m = auto()
    om_m = auto()
    th = auto()
    om = auto()
    th_h = auto()
    om_h = auto()
    acc = auto()
    acc_h = auto()
    tau_s = auto()
    tau_b = auto()


@njit(inline=True)
def leg_passive_torque(m, th_h, om_h):
    """The leg's own torque about the knee: damping, stiffness, gravity, anatomical limits."""
    tau = -m[Mech.b_h] * om_h - m[Mech.k_h] * th_h - m[Mech.k_grav] * math.sin(th_h)
    if th_h > KNEE_EXTENSION_LIMIT:  # full extension
        tau -= K_LIMIT * (th_h - KNEE_EXTENSION_LIMIT)
    elif th_h < KNEE_FLEXION_LIMIT:  # the chair behind
        tau -= K_LIMIT * (th_h - KNEE_FLEXION_LIMIT)
    return tau


@njit(inline=True)
def leg_step(m, tau_mus, dt):
    """Uncoupled: the leg alone, in substeps; nothing at the brace or the sensor."""
    n = int(m[Mech.substeps])
    h = dt / n
    th_h, om_h, acc_h = m[Mech.th_h], m[Mech.om_h], 0.0
    for _ in range(n):
        acc_h = (tau_mus + leg_passive_torque(m, th_h, om_h)) / m[Mech.I_h]
        om_h += h * acc_h
        th_h += h * om_h
    m[Mech.th_h], m[Mech.om_h], m[Mech.acc_h] = th_h, om_h, acc_h
    m[Mech.tau_b] = m[Mech.tau_s] = 0.0


@njit(inline=True)
def mech_step(m, tau_m, tau_mus, dt):
    """Advance by dt with motor torque τ_m (at the arm) and muscle torque held constant."""
    if m[Mech.coupled] == 0.0:
        leg_step(m, tau_mus, dt)
        return
    n = int(m[Mech.substeps])
    h = dt / n
    k_t, b_t, k_b, b_b = m[Mech.k_t], m[Mech.b_t], m[Mech.k_b], m[Mech.b_b]
    k_arm, b_arm, b_m = m[Mech.k_arm], m[Mech.b_arm], m[Mech.b_m]
    inv_J_m, inv_J_out, inv_I_h = 1.0 / m[Mech.J_m], 1.0 / m[Mech.J_out], 1.0 / m[Mech.I_h]
    th_m, om_m, th, om = m[Mech.th_m], m[Mech.om_m], m[Mech.th], m[Mech.om]
    th_h0, om_h0 = m[Mech.th_h], m[Mech.om_h]
    # gravity: sin θ linearised about the start of the tick (θ moves < 0.02 rad in 1 ms; the
    # error, < 2e-4 relative, is far below the integration's own)
    th0, s0, c0 = th, math.sin(th), math.cos(th)
    # multi-rate: the stiff drive (cable mode ~100 Hz) in substeps, the leg (brace mode ~9 Hz)
    # once per tick; within the tick the brace sees the leg moving at its velocity
    th_h, sum_tau_b = th_h0, 0.0
    tau_b = grav = acc = 0.0
    for _ in range(n):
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
    if m[Mech.port_imposed] != 0.0:  # the port moves at the velocity it was given
        om_h, acc_h = om_h0, 0.0
    else:
        leg = leg_passive_torque(m, th_h0, om_h0)
        acc_h = (tau_mus - sum_tau_b / n + leg) * inv_I_h
        om_h = om_h0 + dt * acc_h
        th_h = th_h0 + dt * om_h
    m[Mech.th_m], m[Mech.om_m], m[Mech.th], m[Mech.om] = th_m, om_m, th, om
    m[Mech.th_h], m[Mech.om_h] = th_h, om_h
    m[Mech.acc], m[Mech.acc_h], m[Mech.tau_b] = acc, acc_h, tau_b
    m[Mech.tau_s] = tau_b - b_arm * om - grav - m[Mech.I_arm] * acc


class Mechanics:
    """The rig's bodies: a named view over the state array ``m`` (:class:`Mech`) that
    :func:`mech_step` advances."""

    __slots__ = ("_state",)

    def __init__(self, drive: PlantTruth, leg: LegParams, coupled: bool, substeps: int = 4):
        d = drive
        self._state = array(Mech, k_t=d.k_t, b_t=d.b_t, k_b=d.k_b, b_b=d.b_b, k_arm=d.k_arm,
                            b_arm=d.b_arm, b_m=d.b_m, J_m=d.J_m, J_out=d.J_p + d.I_arm,
                            I_arm=d.I_arm, I_h=leg.I_h, b_h=leg.b_h, k_h=leg.k_h,
                            k_grav=leg.k_grav, coupled=coupled, substeps=substeps)

    @property
    def m(self) -> np.ndarray:
        """The state array (:class:`Mech`) the compiled step advances in place."""
        return self._state

    coupled = field(Mech.coupled, "1: leg and exoskeleton move together; 0: the leg alone.")
    port_imposed = field(Mech.port_imposed, "1: θ_h, θ̇_h are set from outside.")
    th = field(Mech.th, "Arm angle θ, rad.")
    om = field(Mech.om, "Arm velocity, rad/s.")
    th_h = field(Mech.th_h, "Leg angle θ_h, rad.")
    om_h = field(Mech.om_h, "Leg velocity, rad/s.")
    acc = field(Mech.acc, "Arm acceleration, rad/s².")
    acc_h = field(Mech.acc_h, "Leg acceleration, rad/s².")
    tau_s = field(Mech.tau_s, "Torque at the sensor (port S), N·m.")
    tau_b = field(Mech.tau_b, "Brace torque (port P), N·m.")

    def set_state(self, theta: float, omega: float) -> None:
        """Put the leg (and, coupled, the exoskeleton with it) at (θ, θ̇), springs relaxed."""
        m = self._state
        m[Mech.th_h] = m[Mech.th] = m[Mech.th_m] = theta
        m[Mech.om_h] = m[Mech.om] = m[Mech.om_m] = omega

    def open_brace(self) -> None:
        """Nothing couples leg and arm any more (nobody on the rig, or the strap undone)."""
        self._state[Mech.k_b] = self._state[Mech.b_b] = 0.0

    def step(self, tau_m: float, tau_mus: float, dt: float) -> None:
        """Advance by dt with motor torque τ_m (at the arm) and muscle torque held constant."""
        mech_step(self._state, float(tau_m), float(tau_mus), float(dt))
