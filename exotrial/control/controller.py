"""The paper's controller (Figure 3), one :meth:`Controller.step` per 1 ms tick.

Per tick, in order:

1. Kalman observer (current-estimator form) corrects (θ̂, θ̂̇) with the encoder angle.
2. Inertia compensator (§2.2.2): IMU angular acceleration through the Butterworth low-pass
   H_lo, torque ``tau_ic = -I_c · a_f``. I_c multiplies the filter *output*, so switching I_c
   (catch trials) changes the torque at once but never the filter state.
3. Admittance model, eqs. (1)-(7): ``tau_net = tau_s + tau_ic`` drives the predictor-corrector,
   giving the reference q_ref = [θ_r, θ̇_r, ξ_r].
4. LQ tracking with error integral: ``tau_cmd = J_d θ̈_r + b_m θ̇_r - K (q̂ - q_ref)``
   (reference feed-forward plus LQ feedback), saturated; a saturated or overridden command
   re-syncs the reference to the estimate (:meth:`Controller.resync`). The measured sensor
   torque is *not* fed forward to the motor: through the compliant cable (actuator and sensor
   non-collocated) that positive force feedback destabilises the ~100 Hz drive mode, the
   instability §2.1 warns of; the LQ loop rejects the user's torque on its own.
5. Observer prediction with the torque actually sent, after the safety's limits
   (:func:`sent`).

Each step is a compiled function over the controller's state arrays (numba, one source: the
real rig's loop calls them from Python, the simulated-time loop inlines them); the classes are
named views over the same arrays.
"""

from __future__ import annotations

from enum import auto
from typing import NamedTuple

import numpy as np

from ..jit.compiler import njit
from ..jit.layout import Layout, array, field
from .admittance import Adm, AdmittanceModel, admittance_step
from .design import Design, design
from .params import ControllerParams, DriveModel


class Sos(Layout):
    """A low-pass section's row: its coefficients (a0 = 1), then its state."""

    b0 = auto()
    b1 = auto()
    b2 = auto()
    a1 = auto()
    a2 = auto()
    z1 = auto()
    z2 = auto()


@njit(inline=True)
def lowpass_step(lp, x):
    """The cascade of second-order sections, direct form II transposed."""
    for i in range(lp.shape[0]):
        y = lp[i, Sos.b0] * x + lp[i, Sos.z1]
        lp[i, Sos.z1] = lp[i, Sos.b1] * x - lp[i, Sos.a1] * y + lp[i, Sos.z2]
        lp[i, Sos.z2] = lp[i, Sos.b2] * x - lp[i, Sos.a2] * y
        x = y
    return x


class LowPass:
    """Cascade of second-order sections: a view over its rows ``a``
    (b0, b1, b2, a1, a2, z1, z2), one per section, which :func:`lowpass_step` advances."""

    __slots__ = ("a",)

    def __init__(self, sos: tuple[tuple[float, ...], ...]):
        """``sos``: scipy's sections, rows of (b0, b1, b2, a0, a1, a2)."""
        self.a = np.zeros((len(sos), len(Sos)))
        for row, (b0, b1, b2, a0, a1, a2) in zip(self.a, sos, strict=True):
            row[Sos.b0], row[Sos.b1], row[Sos.b2] = b0 / a0, b1 / a0, b2 / a0
            row[Sos.a1], row[Sos.a2] = a1 / a0, a2 / a0

    def reset(self, x: float = 0.0) -> None:
        """Set the state to the steady state for a constant input x (no transient)."""
        for row in self.a:
            b0, b1, b2, a1, a2 = row[Sos.b0], row[Sos.b1], row[Sos.b2], row[Sos.a1], row[Sos.a2]
            y = x * (b0 + b1 + b2) / (1.0 + a1 + a2)
            row[Sos.z2] = b2 * x - a2 * y
            row[Sos.z1] = b1 * x - a1 * y + row[Sos.z2]
            x = y

    def step(self, x: float) -> float:
        return lowpass_step(self.a, float(x))


class Ctl(Layout):
    """The controller's state: the design's gains (set once), then what changes per tick."""

    T = auto()
    K1 = auto()
    K2 = auto()
    K3 = auto()
    a12 = auto()
    a22 = auto()
    bu1 = auto()
    bu2 = auto()
    M1 = auto()
    M2 = auto()
    J_d = auto()
    b_m = auto()
    tau_max = auto()
    th_pred = auto()
    om_pred = auto()
    theta_hat = auto()
    omega_hat = auto()
    xi_hat = auto()
    a_f = auto()
    tau_ic = auto()
    tau_cmd = auto()
    I_c = auto()


@njit(inline=True)
def correct(c, theta_meas, has_theta):
    """The Kalman observer's correction by this tick's angle (none without one)."""
    innov = theta_meas - c[Ctl.th_pred] if has_theta else 0.0
    th = c[Ctl.th_pred] + c[Ctl.M1] * innov
    om = c[Ctl.om_pred] + c[Ctl.M2] * innov
    c[Ctl.xi_hat] += 0.5 * c[Ctl.T] * (c[Ctl.theta_hat] + th)
    c[Ctl.theta_hat], c[Ctl.omega_hat] = th, om


@njit(inline=True)
def predict(c, tau, tau_s):
    """The observer's prediction for the next tick with the torque sent this tick."""
    ua = tau + tau_s
    th, om = c[Ctl.theta_hat], c[Ctl.omega_hat]
    c[Ctl.th_pred] = th + c[Ctl.a12] * om + c[Ctl.bu1] * ua
    c[Ctl.om_pred] = c[Ctl.a22] * om + c[Ctl.bu2] * ua


@njit(inline=True)
def resync(c, adm):
    """Anti-windup: the admittance reference restarts from the estimated state."""
    adm[Adm.theta], adm[Adm.omega] = c[Ctl.theta_hat], c[Ctl.omega_hat]
    c[Ctl.xi_hat] = adm[Adm.xi]


class ControlArrays(NamedTuple):
    """The controller's arrays, the bundle its compiled :func:`step` takes."""

    ctl: np.ndarray  #: :class:`Ctl`
    adm: np.ndarray  #: the admittance model's :class:`~.admittance.Adm`
    lowpass: np.ndarray  #: the compensator's low-pass H_lo, rows of :class:`Sos`


@njit(inline=True)
def saturate(tau, lim):
    """The torque limit's one clamp, to +-``lim`` (the safety's, and the controller's alone)."""
    return lim if tau > lim else (-lim if tau < -lim else tau)


@njit(inline=True)
def step(control, theta_meas, has_theta, tau_s, acc):
    """One tick up to the command: observer correction, compensator (§2.2.2), admittance
    (eqs. 1-7), LQ; the torque asked for, before any limit (:func:`sent` follows)."""
    c, adm, lp = control.ctl, control.adm, control.lowpass
    correct(c, theta_meas, has_theta)  # 1. observer correction
    th, om = c[Ctl.theta_hat], c[Ctl.omega_hat]
    a_f = lowpass_step(lp, acc)  # 2. inertia compensator, §2.2.2
    c[Ctl.a_f] = a_f
    tau_ic = -c[Ctl.I_c] * a_f
    c[Ctl.tau_ic] = tau_ic
    f_ref = admittance_step(adm, tau_s + tau_ic)  # 3. admittance model, eqs. (1)-(7)
    # 4. LQ tracking with error integral
    return (c[Ctl.J_d] * f_ref + c[Ctl.b_m] * adm[Adm.omega]
            - c[Ctl.K1] * (th - adm[Adm.theta]) - c[Ctl.K2] * (om - adm[Adm.omega])
            - c[Ctl.K3] * (c[Ctl.xi_hat] - adm[Adm.xi]))


@njit(inline=True)
def sent(control, tau, asked, tau_s):
    """After the limits: a torque sent that is not the one asked for (saturated, overridden)
    re-syncs the reference (anti-windup); 5. the observer predicts with the torque sent."""
    c = control.ctl
    if tau != asked:
        resync(c, control.adm)
    c[Ctl.tau_cmd] = tau
    predict(c, tau, tau_s)


@njit(inline=True)
def step_alone(control, theta_meas, has_theta, tau_s, acc):
    """The controller on its own (no safety around it): :func:`step` saturated at its
    ``tau_max``, then :func:`sent`."""
    asked = step(control, theta_meas, has_theta, tau_s, acc)
    tau = saturate(asked, control.ctl[Ctl.tau_max])
    sent(control, tau, asked, tau_s)
    return tau


@njit(refcount=False)
def step_from_python(ctl, adm, lowpass, theta_meas, has_theta, tau_s, acc):
    """:func:`step_alone` called from Python (:meth:`Controller.step`): the bundle's arrays
    passed one by one, which numba types in C (a NamedTuple argument costs ~0.4 µs a call
    to type in Python), and bundled here by name."""
    return step_alone(ControlArrays(ctl=ctl, adm=adm, lowpass=lowpass), theta_meas, has_theta,
                      tau_s, acc)


class Controller:
    """Admittance controller with emulated inertia compensation (paper §2.2, Figure 3): a
    named view over its state ``c`` (:class:`Ctl`), its admittance model's ``adm.a`` and its
    low-pass's ``lp.a``, the arrays the compiled functions advance."""

    __slots__ = ("d", "adm", "lp", "_state", "arrays")

    def __init__(self, drive: DriveModel, params: ControllerParams, tau_max: float | None = None,
                 d: Design | None = None):
        self.d: Design = design(drive, params) if d is None else d  # d: designed elsewhere
        d = self.d
        # virtual damping and stiffness cancel the arm's (§2.2.2): b̄ = -b_arm, k̄ = -k_arm
        self.adm = AdmittanceModel(params.dt, params.I_e_d, -drive.b_arm, -drive.k_arm)
        self.lp = LowPass(d.sos)
        # the safety's limit (config.safety_limits caps it at the drive's), else the drive's
        lim = drive.torque_limit if tau_max is None else tau_max
        (K1, K2, K3), (_, a12, a22), (bu1, bu2), (M1, M2) = d.K, d.A, d.Bu, d.M
        self._state = array(Ctl, T=params.dt, K1=K1, K2=K2, K3=K3, a12=a12, a22=a22, bu1=bu1,
                            bu2=bu2, M1=M1, M2=M2, J_d=d.J_d, b_m=d.b_m, tau_max=lim)
        #: the bundle the compiled step takes (the same arrays as the views')
        self.arrays = ControlArrays(self._state, self.adm.a, self.lp.a)
        self.reset(0.0)

    @property
    def c(self) -> np.ndarray:
        """The state array (:class:`Ctl`) the compiled functions advance in place."""
        return self._state

    T = field(Ctl.T, "Control period, s.")
    tau_max = field(Ctl.tau_max, "Command saturation, N·m.")
    I_c = field(Ctl.I_c, "Inertia-compensation gain, kg·m² (negative: assistance).")
    theta_hat = field(Ctl.theta_hat, "Observer's angle, rad.")
    omega_hat = field(Ctl.omega_hat, "Observer's velocity, rad/s.")
    xi_hat = field(Ctl.xi_hat, "Observer's angle integral, rad·s.")
    a_f = field(Ctl.a_f, "Filtered IMU acceleration, rad/s².")
    tau_ic = field(Ctl.tau_ic, "Compensator torque, N·m.")
    tau_cmd = field(Ctl.tau_cmd, "Last torque command, N·m.")

    def reset(self, theta: float, omega: float = 0.0, tau_s: float = 0.0) -> None:
        """Start from the measured state: reference, observer and filter all consistent."""
        self.adm.reset(theta, omega, tau_s)
        self.lp.reset(0.0)
        c = self._state
        c[Ctl.th_pred], c[Ctl.om_pred] = theta, omega
        c[Ctl.theta_hat], c[Ctl.omega_hat], c[Ctl.xi_hat] = theta, omega, 0.0
        c[Ctl.a_f] = c[Ctl.tau_ic] = c[Ctl.tau_cmd] = 0.0

    def resync(self) -> None:
        """Anti-windup: when the torque asked for cannot be given (saturation, a safety limit),
        restart the admittance reference from the estimated state so it cannot run away (the
        model is unstable on its own, §2.2.1) and nothing jumps when tracking resumes."""
        resync(self._state, self.adm.a)

    # floats, whatever a backend hands over: another argument type would compile mid-trial
    def step(self, theta_meas: float | None, tau_s: float, acc: float) -> float:
        """One tick: encoder angle (rad), sensor torque (N·m), IMU acceleration (rad/s²).

        ``theta_meas`` None: no new angle this tick (a CAN answer came late); the observer
        then predicts only. Fed the previous angle instead, it would see the arm stop for a
        tick and the LQ loop answer that phantom with a full-scale torque spike."""
        has = theta_meas is not None
        c = self.arrays
        return step_from_python(c.ctl, c.adm, c.lowpass,
                                0.0 if theta_meas is None else float(theta_meas), has,
                                float(tau_s), float(acc))

    def correct(self, theta_meas: float | None) -> tuple[float, float]:
        """The Kalman observer's correction by this tick's angle (none without one)."""
        has = theta_meas is not None
        correct(self._state, 0.0 if theta_meas is None else float(theta_meas), has)
        return self.theta_hat, self.omega_hat

    def predict(self, tau: float, tau_s: float) -> None:
        """The observer's prediction for the next tick with the torque sent this tick."""
        predict(self._state, float(tau), float(tau_s))
