"""The controller's tick compiled (the plain reference: :mod:`exotrial.control.controller`).

State: ``c``, a float64 array indexed by the names below (parameters first, then state), and
``lp``, the compensator's low-pass as rows ``(b0, b1, b2, a1, a2, z1, z2)`` per second-order
section. Every function mirrors the reference's method of the same name operation for
operation, so the two agree to the last bit.
"""

from __future__ import annotations

import numpy as np

from ..control.admittance import (
    A1,
    A2,
    A3,
    A4,
    AV1,
    AV2,
    AV3,
    AV4,
    B1,
    B2,
    B3,
    B4,
    BV1,
    BV2,
    BV3,
    BV4,
)
from ..control.controller import Controller, LowPass
from ..control.design import Design
from ..control.params import ControllerParams, DriveModel
from .jit import njit

# parameters
T, K1, K2, K3, A12, A22, BU1, BU2, M1, M2, J_D, B_M, TAU_MAX, C_TH, C_OM, C_U = range(16)
# state
(TH_PRED, OM_PRED, THETA_HAT, OMEGA_HAT, XI_HAT, A_F, TAU_IC, TAU_CMD, I_C, ADM_TH, ADM_OM,
 ADM_XI, F0, F1, F2, F3) = range(16, 32)
SIZE = 32
_PARAMS = ("T", "K1", "K2", "K3", "a12", "a22", "bu1", "bu2", "M1", "M2", "J_d", "b_m",
           "tau_max")
_STATE = ("th_pred", "om_pred", "theta_hat", "omega_hat", "xi_hat", "a_f", "tau_ic", "tau_cmd",
          "I_c")
_ADM = ("theta", "omega", "xi", "f0", "f1", "f2", "f3")


@njit(inline=True)
def lowpass_step(lp, x):
    """:meth:`LowPass.step`: cascade of sections, direct form II transposed."""
    for i in range(lp.shape[0]):
        y = lp[i, 0] * x + lp[i, 5]
        lp[i, 5] = lp[i, 1] * x - lp[i, 3] * y + lp[i, 6]
        lp[i, 6] = lp[i, 2] * x - lp[i, 4] * y
        x = y
    return x


@njit(inline=True)
def admittance_step(c, u):
    """:meth:`PredictorCorrector.step`, eqs. (4)-(7)."""
    Ts = c[T]
    T2 = Ts * Ts
    th, om, f0, f1, f2, f3 = c[ADM_TH], c[ADM_OM], c[F0], c[F1], c[F2], c[F3]
    th_p = th + Ts * om + T2 * (A1 * f0 + A2 * f1 + A3 * f2 + A4 * f3)  # eq. (4)
    om_p = (th_p - th + T2 * (AV1 * f0 + AV2 * f1 + AV3 * f2 + AV4 * f3)) / Ts  # eq. (5)
    c_th, c_om, cu = c[C_TH], c[C_OM], c[C_U] * u
    f_p = c_th * th_p + c_om * om_p + cu
    th_c = th + Ts * om + T2 * (B1 * f_p + B2 * f0 + B3 * f1 + B4 * f2)  # eq. (6)
    om_c = (th_c - th + T2 * (BV1 * f_p + BV2 * f0 + BV3 * f1 + BV4 * f2)) / Ts  # eq. (7)
    f_c = c_th * th_c + c_om * om_c + cu
    c[ADM_XI] += 0.5 * Ts * (th + th_c)
    c[ADM_TH], c[ADM_OM] = th_c, om_c
    c[F3], c[F2], c[F1], c[F0] = f2, f1, f0, f_c
    return f_c


@njit(inline=True)
def correct(c, theta_meas, has_theta):
    """:meth:`Controller.correct`: the Kalman observer's correction (none without an angle)."""
    innov = theta_meas - c[TH_PRED] if has_theta else 0.0
    th = c[TH_PRED] + c[M1] * innov
    om = c[OM_PRED] + c[M2] * innov
    c[XI_HAT] += 0.5 * c[T] * (c[THETA_HAT] + th)
    c[THETA_HAT], c[OMEGA_HAT] = th, om


@njit(inline=True)
def predict(c, tau, tau_s):
    """:meth:`Controller.predict`: the observer's prediction with the torque sent."""
    ua = tau + tau_s
    th, om = c[THETA_HAT], c[OMEGA_HAT]
    c[TH_PRED] = th + c[A12] * om + c[BU1] * ua
    c[OM_PRED] = c[A22] * om + c[BU2] * ua


@njit(inline=True)
def resync(c):
    """:meth:`Controller.resync`: anti-windup, the reference restarts from the estimate."""
    c[ADM_TH], c[ADM_OM] = c[THETA_HAT], c[OMEGA_HAT]
    c[XI_HAT] = c[ADM_XI]


@njit(inline=True)
def step(c, lp, theta_meas, has_theta, tau_s, acc):
    """:meth:`Controller.step`: observer, compensator (§2.2.2), admittance (eqs. 1-7), LQ."""
    correct(c, theta_meas, has_theta)
    th, om = c[THETA_HAT], c[OMEGA_HAT]
    a_f = lowpass_step(lp, acc)
    c[A_F] = a_f
    tau_ic = -c[I_C] * a_f  # the inertia compensator, §2.2.2
    c[TAU_IC] = tau_ic
    f_ref = admittance_step(c, tau_s + tau_ic)
    u = (c[J_D] * f_ref + c[B_M] * c[ADM_OM]
         - c[K1] * (th - c[ADM_TH]) - c[K2] * (om - c[ADM_OM])
         - c[K3] * (c[XI_HAT] - c[ADM_XI]))
    tau = u
    lim = c[TAU_MAX]
    if tau > lim or tau < -lim:
        tau = lim if tau > 0 else -lim
        resync(c)
    c[TAU_CMD] = tau
    predict(c, tau, tau_s)
    return tau


def pack(ctl: Controller) -> tuple[np.ndarray, np.ndarray]:
    """The arrays (c, lp) of a plain controller's parameters and state."""
    adm = ctl.adm
    c = np.array([getattr(ctl, n) for n in _PARAMS] + [adm.c_theta, adm.c_omega, adm.c_u]
                 + [getattr(ctl, n) for n in _STATE] + [getattr(adm, n) for n in _ADM])
    return c, lowpass_array(ctl.lp)


def lowpass_array(lp: LowPass) -> np.ndarray:
    """A :class:`LowPass` as rows ``(b0, b1, b2, a1, a2, z1, z2)``, one per section."""
    return np.array([list(s) + [z1, z2] for s, z1, z2 in zip(lp._sos, lp._z1, lp._z2,
                                                              strict=True)])


def unpack_lowpass(a: np.ndarray, lp: LowPass) -> None:
    """Write :func:`lowpass_array`'s state back into the :class:`LowPass`."""
    lp._z1[:] = a[:, 5].tolist()
    lp._z2[:] = a[:, 6].tolist()


def unpack(c: np.ndarray, lp: np.ndarray, ctl: Controller) -> None:
    """Write the arrays' state back into a plain controller."""
    for i, n in enumerate(_STATE):
        setattr(ctl, n, float(c[TH_PRED + i]))
    for i, n in enumerate(_ADM):
        setattr(ctl.adm, n, float(c[ADM_TH + i]))
    unpack_lowpass(lp, ctl.lp)


class _AdmittanceView:
    """The admittance reference (θ_r, θ̇_r, ξ_r) of a :class:`CompiledController`."""

    __slots__ = ("_c",)

    def __init__(self, c: np.ndarray):
        self._c = c

    theta = property(lambda self: float(self._c[ADM_TH]))
    omega = property(lambda self: float(self._c[ADM_OM]))
    xi = property(lambda self: float(self._c[ADM_XI]))


def _field(i: int, doc: str) -> property:
    def get(self) -> float:
        return float(self.c[i])

    def set_(self, v: float) -> None:
        self.c[i] = v

    return property(get, set_, doc=doc)


class CompiledController:
    """The controller the worker runs: :class:`Controller`'s interface over the compiled
    tick. Built from a plain one (the design, the reset); its state lives in ``c`` and ``lp``,
    which the compiled trial loop uses directly."""

    def __init__(self, drive: DriveModel, params: ControllerParams, tau_max: float | None = None,
                 d: Design | None = None):
        self.ref = Controller(drive, params, tau_max, d)
        self.d, self.T, self.tau_max = self.ref.d, self.ref.T, self.ref.tau_max
        self.c, self.lp = pack(self.ref)
        self.adm = _AdmittanceView(self.c)

    I_c = _field(I_C, "Inertia-compensation gain, kg·m² (negative: assistance).")
    theta_hat = _field(THETA_HAT, "Observer's angle, rad.")
    omega_hat = _field(OMEGA_HAT, "Observer's velocity, rad/s.")
    xi_hat = _field(XI_HAT, "Observer's angle integral, rad·s.")
    a_f = _field(A_F, "Filtered IMU acceleration, rad/s².")
    tau_ic = _field(TAU_IC, "Compensator torque, N·m.")
    tau_cmd = _field(TAU_CMD, "Last torque command, N·m.")

    def reset(self, theta: float, omega: float = 0.0, tau_s: float = 0.0) -> None:
        """:meth:`Controller.reset` (between trials: not timed)."""
        self.ref.I_c = self.I_c
        self.ref.reset(theta, omega, tau_s)
        self.c[:], self.lp[:] = pack(self.ref)

    def resync(self) -> None:
        resync(self.c)

    # floats, whatever a backend hands over: another argument type would compile mid-trial
    def step(self, theta_meas: float | None, tau_s: float, acc: float) -> float:
        has = theta_meas is not None
        return step(self.c, self.lp, 0.0 if theta_meas is None else float(theta_meas), has,
                    float(tau_s),
                    float(acc))

    def correct(self, theta_meas: float | None) -> tuple[float, float]:
        has = theta_meas is not None
        correct(self.c, 0.0 if theta_meas is None else float(theta_meas), has)
        return self.theta_hat, self.omega_hat

    def predict(self, tau: float, tau_s: float) -> None:
        predict(self.c, float(tau), float(tau_s))
