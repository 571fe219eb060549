"""The safety's and the sensors' compiled checks, run every tick by :func:`.tick.control_tick`.

:class:`~exotrial.device.safety.Safety` and
:class:`~exotrial.device.plausibility.Plausibility` are the named views over their arrays
(:class:`~.state.Guard`, :class:`~.state.Check`); the Python methods there call these.
"""

from __future__ import annotations

import math

from ..control.controller import lowpass_step
from ..jit.compiler import njit
from ..trips import (
    ANGLE_HARD,
    ANGLE_LIMIT,
    ENERGY,
    NONFINITE,
    OSCILLATION,
    SATURATED,
    SENSOR,
    SENSOR_IMPLAUSIBLE,
    SENSOR_STALE,
    STALE,
    VELOCITY,
)
from .state import Age, Plaus, PlausLP, Saf, Trial


@njit(inline=True)
def trip(f, code, t):
    """:meth:`Safety.trip`: every trip sets its flag; the first is kept with its time, and
    True says so (its caller then writes the trip's values, ``Saf.v_*``)."""
    first = f[Saf.TRIP_CODE] == 0.0
    if first:
        f[Saf.TRIP_CODE], f[Saf.TRIP_T] = code, t
    f[Saf.FLAGS] = int(f[Saf.FLAGS]) | code
    return first


@njit(inline=True)
def limits_check(f, t, theta, omega, tau_s, tau, dt):
    """The velocity, sensor-range, hard-angle and stale-encoder trips."""
    if abs(omega) > f[Saf.VEL_LIMIT] and trip(f, VELOCITY, t):
        f[Saf.v_omega] = omega
    if (abs(tau_s) > 2 * f[Saf.TORQUE_LIMIT] or abs(theta) > math.pi) and trip(f, SENSOR, t):
        f[Saf.v_tau_s], f[Saf.v_theta] = tau_s, theta
    margin = f[Saf.HARD_MARGIN]
    beyond = theta > f[Saf.ANGLE_MAX] + margin or theta < f[Saf.ANGLE_MIN] - margin
    if beyond and trip(f, ANGLE_HARD, t):
        f[Saf.v_theta] = theta
    f[Saf.SAME_S] = f[Saf.SAME_S] + dt if theta == f[Saf.LAST_THETA] else 0.0
    f[Saf.LAST_THETA] = theta
    stuck = f[Saf.SAME_S] >= f[Saf.STALE_S] and abs(tau) > f[Saf.STALE_TORQUE]
    if stuck and trip(f, STALE, t):
        f[Saf.v_tau], f[Saf.v_unchanged_s] = tau, f[Saf.SAME_S]


@njit(inline=True)
def energy_check(guard, t, e):
    """The passivity observer over a sliding window: ENERGY when its sum passes the budget."""
    f, ebuf = guard.safety, guard.energy
    i = int(f[Saf.E_I])
    f[Saf.E_SUM] += e - ebuf[i]
    ebuf[i] = e
    f[Saf.E_I] = (i + 1) % ebuf.shape[0]
    if f[Saf.E_SUM] > f[Saf.PEAK_E]:
        f[Saf.PEAK_E] = f[Saf.E_SUM]
    if f[Saf.E_SUM] > f[Saf.E_BUDGET] and trip(f, ENERGY, t):
        f[Saf.v_energy_J] = f[Saf.E_SUM]


@njit(inline=True)
def oscillation_check(f, t, tau):
    """OSCILLATION: the command's RMS above the voluntary band passes its bound."""
    f[Saf.LP_S] += f[Saf.A_OSC] * (tau - f[Saf.LP_S])
    hp = tau - f[Saf.LP_S]
    f[Saf.OSC_MS] += f[Saf.K_OSC] * (hp * hp - f[Saf.OSC_MS])
    if f[Saf.OSC_MS] > f[Saf.PEAK_OSC] ** 2:
        f[Saf.PEAK_OSC] = math.sqrt(f[Saf.OSC_MS])
    if f[Saf.OSC_MS] > f[Saf.OSC_RMS] ** 2 and trip(f, OSCILLATION, t):
        f[Saf.v_rms_Nm] = math.sqrt(f[Saf.OSC_MS])


@njit(inline=True)
def clamp(f, tau, theta):
    """The torque that may be sent: within the torque limit (SATURATED), none that pushes
    further past an angle limit (ANGLE_LIMIT). The one torque clamp of the tick."""
    lim = f[Saf.TORQUE_LIMIT]
    if tau > lim or tau < -lim:
        tau = lim if tau > 0 else -lim
        f[Saf.FLAGS] = int(f[Saf.FLAGS]) | SATURATED
    if (theta > f[Saf.ANGLE_MAX] and tau > 0) or (theta < f[Saf.ANGLE_MIN] and tau < 0):
        tau = 0.0
        f[Saf.FLAGS] = int(f[Saf.FLAGS]) | ANGLE_LIMIT
    return tau


@njit(inline=True)
def safety_check(guard, t, tau, theta, omega, tau_s, tau_ic, dt):
    """:meth:`Safety.check`: the torque that may be sent (0 once tripped)."""
    f = guard.safety
    f[Saf.FLAGS] = int(f[Saf.FLAGS]) & ~(ANGLE_LIMIT | SATURATED)
    if not math.isfinite(tau + theta + omega + tau_s):
        if trip(f, NONFINITE, t):
            f[Saf.v_tau], f[Saf.v_theta], f[Saf.v_omega], f[Saf.v_tau_s] = (tau, theta, omega,
                                                                            tau_s)
        return 0.0
    limits_check(f, t, theta, omega, tau_s, tau, dt)
    energy_check(guard, t, tau_ic * omega * dt)
    oscillation_check(f, t, tau)
    if f[Saf.TRIP_CODE] != 0.0 or f[Saf.HOLD_ZERO] != 0.0:
        return 0.0
    return clamp(f, tau, theta)


@njit(inline=True)
def implausible(f, which, imu_err, torque_err, a_enc, ticks, t):
    """SENSOR_IMPLAUSIBLE with its values: which comparison (1 IMU, 2 torque) and for how
    many ticks."""
    if trip(f, SENSOR_IMPLAUSIBLE, t):
        f[Saf.v_imu_err], f[Saf.v_torque_err], f[Saf.v_which] = imu_err, torque_err, which
        f[Saf.v_a_enc], f[Saf.v_ticks] = a_enc, ticks


@njit(inline=True)
def cross_check(f, check, t, theta, acc, tau_s, tau_cmd):
    """:meth:`Plausibility.step`: the IMU against the encoder, the torque sensor against the
    drive model; a disagreement held for ``PLAUS_FOR`` trips SENSOR_IMPLAUSIBLE."""
    p, plp = check.state, check.lowpasses
    dt = p[Plaus.P_DT]
    th2, th1 = p[Plaus.P_TH2], p[Plaus.P_TH1]
    p[Plaus.P_TH2], p[Plaus.P_TH1] = th1, theta
    d2 = (theta - 2.0 * th1 + th2) / (dt * dt)
    d1 = (theta - th2) / (2.0 * dt)
    tau_s_prev, tau_cmd_prev = p[Plaus.P_PREV_S], p[Plaus.P_PREV_C]
    p[Plaus.P_PREV_S], p[Plaus.P_PREV_C] = tau_s, tau_cmd
    a_enc = lowpass_step(plp[PlausLP.encoder], d2)
    imu_err = lowpass_step(plp[PlausLP.imu], acc) - a_enc
    torque_err = lowpass_step(plp[PlausLP.sensor], tau_s_prev) - lowpass_step(
        plp[PlausLP.model], p[Plaus.P_JD] * d2 + p[Plaus.P_BM] * d1 - tau_cmd_prev)
    p[Plaus.P_IMU_ERR], p[Plaus.P_TQ_ERR] = imu_err, torque_err
    p[Plaus.P_PEAK_IMU] = max(p[Plaus.P_PEAK_IMU], abs(imu_err))
    p[Plaus.P_PEAK_TQ] = max(p[Plaus.P_PEAK_TQ], abs(torque_err))
    n = f[Saf.PLAUS_FOR] / dt
    p[Plaus.P_OVER_IMU] = p[Plaus.P_OVER_IMU] + 1 if abs(imu_err) > f[Saf.IMU_DISAGREE] else 0.0
    p[Plaus.P_OVER_TQ] = p[Plaus.P_OVER_TQ] + 1 if abs(torque_err) > f[Saf.TORQUE_DISAGREE] else 0.0
    if f[Saf.TRIP_CODE] != 0.0:
        return
    if p[Plaus.P_OVER_IMU] >= n:
        implausible(f, 1.0, imu_err, torque_err, a_enc, p[Plaus.P_OVER_IMU], t)
    elif p[Plaus.P_OVER_TQ] >= n:
        implausible(f, 2.0, imu_err, torque_err, a_enc, p[Plaus.P_OVER_TQ], t)


@njit(inline=True)
def freshness(L, ages):
    """Count the ticks with a new torque and IMU value, keep the oldest each had to use."""
    age_tau, age_imu = ages[Age.tau], ages[Age.imu]
    if age_tau == 0.0:
        L[Trial.torque_new] += 1.0
    elif age_tau > L[Trial.torque_age_max]:
        L[Trial.torque_age_max] = age_tau
    if age_imu == 0.0:
        L[Trial.imu_new] += 1.0
    elif age_imu > L[Trial.imu_age_max]:
        L[Trial.imu_age_max] = age_imu


@njit(inline=True)
def sensor_stale(f, t, coupled, age_tau, age_imu):
    """SENSOR_STALE: a sensor the trial needs has sent nothing new for too long (values: both
    ages in ms, which one, its age in s)."""
    tq_old = coupled and age_tau > f[Saf.TORQUE_MAX_AGE]
    if (tq_old or age_imu > f[Saf.IMU_MAX_AGE]) and f[Saf.TRIP_CODE] == 0.0:
        trip(f, SENSOR_STALE, t)
        f[Saf.v_torque_age_ms], f[Saf.v_imu_age_ms] = age_tau * 1e3, age_imu * 1e3
        f[Saf.v_which], f[Saf.v_age_s] = (1.0, age_tau) if tq_old else (2.0, age_imu)
