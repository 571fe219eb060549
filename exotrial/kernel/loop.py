"""The trial loop's tick compiled: task, safety, plausibility, and a run of ticks.

Plain references: :class:`~exotrial.taskmath.SprintTask`,
:meth:`~exotrial.device.safety.Safety.check`,
:class:`~exotrial.device.plausibility.Plausibility` and
:meth:`~exotrial.device.trial.TrialLoop.tick` on a :class:`~exotrial.sim.rig.SimRig`.
:func:`run` is what the worker calls in simulated time: ticks until a given count, a trip or
the end, each writing its sample row.
"""

from __future__ import annotations

import math

from .. import taskmath
from ..channels import CHANNELS
from ..control import controller as ctl
from ..control.admittance import Adm
from ..control.controller import Ctl
from ..jit.compiler import njit
from ..taskmath import Task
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
from . import world as kw

# safety: limits, then state (a trip: its code, time and up to five values)
(TORQUE_LIMIT, ANGLE_MIN, ANGLE_MAX, VEL_LIMIT, E_BUDGET, OSC_RMS, STALE_S, STALE_TORQUE,
 HARD_MARGIN, A_OSC, K_OSC, TORQUE_MAX_AGE, IMU_MAX_AGE, IMU_DISAGREE, TORQUE_DISAGREE,
 PLAUS_FOR, TRIP_CODE, TRIP_T, TV0, TV1, TV2, TV3, TV4, FLAGS, HOLD_ZERO, E_I, E_SUM, LP_S,
 OSC_MS, PEAK_E, PEAK_OSC, LAST_THETA, SAME_S) = range(33)
SAFETY_SIZE = 33
# plausibility
(P_DT, P_JD, P_BM, P_TH2, P_TH1, P_PREV_S, P_PREV_C, P_OVER_IMU, P_OVER_TQ, P_PEAK_IMU,
 P_PEAK_TQ, P_IMU_ERR, P_TQ_ERR) = range(13)
PLAUS_SIZE = 13
# the trial
(L_DT, L_N, L_K, L_T, L_IC, L_THIMU, L_COUPLED, L_TAU_OFF, L_IMU_BIAS, L_TQ_NEW, L_IMU_NEW,
 L_TQ_AGE, L_IMU_AGE, L_SW) = range(14)
LOOP_SIZE = 14
N_CHANNELS = len(CHANNELS)  # frozen by numba as a constant


@njit(inline=True)
def trip(f, code, t, v0, v1, v2, v3, v4):
    """:meth:`Safety.trip`: the first trip is kept with its values; every one sets its flag."""
    if f[TRIP_CODE] == 0.0:
        f[TRIP_CODE], f[TRIP_T] = code, t
        f[TV0], f[TV1], f[TV2], f[TV3], f[TV4] = v0, v1, v2, v3, v4
    f[FLAGS] = int(f[FLAGS]) | code


@njit(inline=True)
def safety_check(f, ebuf, t, tau, theta, omega, tau_s, tau_ic, dt):
    """:meth:`Safety.check`: the torque that may be sent (0 once tripped)."""
    f[FLAGS] = int(f[FLAGS]) & ~(ANGLE_LIMIT | SATURATED)
    if not math.isfinite(tau + theta + omega + tau_s):
        trip(f, NONFINITE, t, tau, theta, omega, tau_s, 0.0)
        return 0.0
    if abs(omega) > f[VEL_LIMIT]:
        trip(f, VELOCITY, t, omega, 0.0, 0.0, 0.0, 0.0)
    if abs(tau_s) > 2 * f[TORQUE_LIMIT] or abs(theta) > math.pi:
        trip(f, SENSOR, t, tau_s, theta, 0.0, 0.0, 0.0)
    if theta > f[ANGLE_MAX] + f[HARD_MARGIN] or theta < f[ANGLE_MIN] - f[HARD_MARGIN]:
        trip(f, ANGLE_HARD, t, theta, 0.0, 0.0, 0.0, 0.0)
    f[SAME_S] = f[SAME_S] + dt if theta == f[LAST_THETA] else 0.0
    f[LAST_THETA] = theta
    if f[SAME_S] >= f[STALE_S] and abs(tau) > f[STALE_TORQUE]:
        trip(f, STALE, t, tau, f[SAME_S], 0.0, 0.0, 0.0)
    e = tau_ic * omega * dt  # passivity observer over a sliding window
    i = int(f[E_I])
    f[E_SUM] += e - ebuf[i]
    ebuf[i] = e
    f[E_I] = (i + 1) % ebuf.shape[0]
    if f[E_SUM] > f[PEAK_E]:
        f[PEAK_E] = f[E_SUM]
    if f[E_SUM] > f[E_BUDGET]:
        trip(f, ENERGY, t, f[E_SUM], 0.0, 0.0, 0.0, 0.0)
    f[LP_S] += f[A_OSC] * (tau - f[LP_S])  # oscillation above the voluntary band
    hp = tau - f[LP_S]
    f[OSC_MS] += f[K_OSC] * (hp * hp - f[OSC_MS])
    if f[OSC_MS] > f[PEAK_OSC] ** 2:
        f[PEAK_OSC] = math.sqrt(f[OSC_MS])
    if f[OSC_MS] > f[OSC_RMS] ** 2:
        trip(f, OSCILLATION, t, math.sqrt(f[OSC_MS]), 0.0, 0.0, 0.0, 0.0)
    if f[TRIP_CODE] != 0.0 or f[HOLD_ZERO] != 0.0:
        return 0.0
    lim = f[TORQUE_LIMIT]
    if tau > lim:
        tau = lim
        f[FLAGS] = int(f[FLAGS]) | SATURATED
    elif tau < -lim:
        tau = -lim
        f[FLAGS] = int(f[FLAGS]) | SATURATED
    if (theta > f[ANGLE_MAX] and tau > 0) or (theta < f[ANGLE_MIN] and tau < 0):
        tau = 0.0
        f[FLAGS] = int(f[FLAGS]) | ANGLE_LIMIT
    return tau


@njit(inline=True)
def cross_check(f, p, plp, t, theta, acc, tau_s, tau_cmd):
    """:meth:`Plausibility.step` and :meth:`TrialLoop._cross_check`: trips
    SENSOR_IMPLAUSIBLE (values: the two errors, which one, the encoder's acceleration, ticks)."""
    dt = p[P_DT]
    th2, th1 = p[P_TH2], p[P_TH1]
    p[P_TH2], p[P_TH1] = th1, theta
    d2 = (theta - 2.0 * th1 + th2) / (dt * dt)
    d1 = (theta - th2) / (2.0 * dt)
    tau_s_prev, tau_cmd_prev = p[P_PREV_S], p[P_PREV_C]
    p[P_PREV_S], p[P_PREV_C] = tau_s, tau_cmd
    a_enc = ctl.lowpass_step(plp[1], d2)
    imu_err = ctl.lowpass_step(plp[0], acc) - a_enc
    torque_err = ctl.lowpass_step(plp[2], tau_s_prev) - ctl.lowpass_step(
        plp[3], p[P_JD] * d2 + p[P_BM] * d1 - tau_cmd_prev)
    p[P_IMU_ERR], p[P_TQ_ERR] = imu_err, torque_err
    p[P_PEAK_IMU] = max(p[P_PEAK_IMU], abs(imu_err))
    p[P_PEAK_TQ] = max(p[P_PEAK_TQ], abs(torque_err))
    n = f[PLAUS_FOR] / dt
    p[P_OVER_IMU] = p[P_OVER_IMU] + 1 if abs(imu_err) > f[IMU_DISAGREE] else 0.0
    p[P_OVER_TQ] = p[P_OVER_TQ] + 1 if abs(torque_err) > f[TORQUE_DISAGREE] else 0.0
    if f[TRIP_CODE] != 0.0:
        return
    if p[P_OVER_IMU] >= n:
        trip(f, SENSOR_IMPLAUSIBLE, t, imu_err, torque_err, 1.0, a_enc, p[P_OVER_IMU])
    elif p[P_OVER_TQ] >= n:
        trip(f, SENSOR_IMPLAUSIBLE, t, imu_err, torque_err, 2.0, a_enc, p[P_OVER_TQ])


@njit(inline=True)
def fresh_and_stale(L, f, t, r):
    """Sensor freshness over the trial and the SENSOR_STALE trip (:meth:`TrialLoop.tick`)."""
    age_tau, age_imu = t - r[kw.TORQUE_T], t - r[kw.IMU_T]
    if age_tau == 0.0:
        L[L_TQ_NEW] += 1.0
    elif age_tau > L[L_TQ_AGE]:
        L[L_TQ_AGE] = age_tau
    if age_imu == 0.0:
        L[L_IMU_NEW] += 1.0
    elif age_imu > L[L_IMU_AGE]:
        L[L_IMU_AGE] = age_imu
    sensor_stale(f, t, L[L_COUPLED] != 0.0, age_tau, age_imu)


@njit(inline=True)
def sensor_stale(f, t, coupled, age_tau, age_imu):
    """SENSOR_STALE: a sensor the trial needs has sent nothing new for too long (values: both
    ages in ms, which one, its age in s)."""
    tq_old = coupled and age_tau > f[TORQUE_MAX_AGE]
    if (tq_old or age_imu > f[IMU_MAX_AGE]) and f[TRIP_CODE] == 0.0:
        which, age = (1.0, age_tau) if tq_old else (2.0, age_imu)
        trip(f, SENSOR_STALE, t, age_tau * 1e3, age_imu * 1e3, which, age, 0.0)


@njit(inline=True)
def tick(L, sw, swk, c, adm, lp, m, r, s, vis, g_buf, g_i, gs_buf, gs_i, f, ebuf, p, plp, ts,
         tbuf, sensed, row):
    """:meth:`TrialLoop.tick` on the simulated rig, in simulated time."""
    dt = L[L_DT]
    k = int(L[L_K])
    t = k * dt
    j = int(L[L_SW])
    if j < sw.shape[0] and t >= sw[j, 0] - 1e-9:  # a scheduled I_c switch
        L[L_IC] = sw[j, 1]
        swk[j] = k
        L[L_SW] = j + 1
    kw.rig_read(r, m, g_buf, g_i, sensed)
    theta, tau_s, acc, gyro = sensed[0], sensed[1], sensed[2], sensed[3]
    tau_s, acc = tau_s - L[L_TAU_OFF], acc - L[L_IMU_BIAS]
    fresh_and_stale(L, f, t, r)
    coupled = L[L_COUPLED] != 0.0
    if coupled:
        c[Ctl.I_c] = L[L_IC]
        tau = ctl.step(c, adm, lp, theta, True, tau_s, acc)
        omega, tau_ic = c[Ctl.omega_hat], c[Ctl.tau_ic]
    else:  # UNCOUPLED: the IMU on the ankle measures the leg
        tau, omega, tau_ic = 0.0, gyro, 0.0
        L[L_THIMU] += dt * (gyro - L[L_THIMU] / 20.0)
        theta = L[L_THIMU]
    sent = safety_check(f, ebuf, t, tau, theta, omega, tau_s, tau_ic, dt)
    if sent != tau and coupled:
        ctl.resync(c, adm)
    tau = sent
    if coupled:
        cross_check(f, p, plp, t, theta, acc, tau_s, tau)
    r[kw.TAU_CMD] = tau if r[kw.ENABLED] != 0.0 else 0.0
    Om = taskmath.task_step(ts, tbuf, omega)
    r[kw.SCR_E], r[kw.SCR_OM], r[kw.SCR_REF] = ts[Task.e_x], Om, ts[Task.Omega_ref]
    kw.rig_advance(r, m, s, vis, gs_buf, gs_i)
    L[L_K] = k + 1
    L[L_T] = t
    row[0], row[1], row[2], row[3], row[4], row[5], row[6] = (t, theta, omega, acc, tau_s, tau,
                                                              tau_ic)
    row[7], row[8], row[9] = L[L_IC], Om, ts[Task.x_ref]
    row[10], row[11] = ts[Task.x_h], ts[Task.e_x]
    row[12], row[13], row[14] = adm[Adm.theta], f[FLAGS], dt
    row[15] = tau  # tau_drive: the simulated drive delivers what it is told


@njit
def run(until, stop_every, L, sw, swk, c, adm, lp, m, r, s, vis, g_buf, g_i, gs_buf, gs_i, f,
        ebuf, p, plp, ts, tbuf, sensed, out):
    """Ticks until tick ``until`` (exclusive) or a trip; sample k goes to ``out[k]``. With
    ``stop_every`` > 0 it also stops at the first multiple of it after the subject reported
    difficulty (where the plain worker, looking every ``stop_every`` ticks, would see it)."""
    while L[L_K] < until:
        tick(L, sw, swk, c, adm, lp, m, r, s, vis, g_buf, g_i, gs_buf, gs_i, f, ebuf, p, plp, ts,
             tbuf, sensed, out[int(L[L_K])])
        if f[TRIP_CODE] != 0.0:
            break
        if stop_every > 0 and s[kw.DIFFICULTY] != 0.0 and int(L[L_K]) % stop_every == 0:
            break
