"""The trial loop's tick compiled: the safety's and plausibility's checks, the control tick
every rig runs, and the simulated rig's run of ticks.

:func:`control_tick` is one control period once the sensors are read; the real rig's
:meth:`~exotrial.device.trial.TrialLoop.tick` calls it from Python between its CAN reads and
writes, :func:`tick` between the simulated rig's compiled ones. :func:`run` is what the worker
calls in simulated time: ticks until a given count, a trip or the end, each writing its sample
row. :class:`~exotrial.device.safety.Safety` and
:class:`~exotrial.device.plausibility.Plausibility` are named views over the arrays here.
"""

from __future__ import annotations

import math
from enum import auto

from .. import taskmath
from ..channels import CHANNELS
from ..control import controller as ctl
from ..control.admittance import Adm
from ..control.controller import Ctl
from ..jit.compiler import njit
from ..jit.layout import Layout
from ..sim import rig
from ..sim.rig import Rig
from ..sim.subject import Subj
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
N_CHANNELS = len(CHANNELS)  # frozen by numba as a constant
UNCOUPLED_LEAK_S = 20.0  # the gyro-integrated UNCOUPLED angle leaks toward 0 with this, s
#: the sensors' reading of one tick, and how old each value is (s; 0: new this tick)
THETA, TAU_S, ACC, GYRO = range(4)
AGE_TAU, AGE_IMU, AGE_POS = range(3)


class Trial(Layout):
    """One trial's state: its constants, then the tick count, the I_c in force, the
    UNCOUPLED angle, the sensors' freshness and how many I_c switches are done."""

    dt = auto()
    n = auto()
    coupled = auto()
    excited = auto()  # commissioning: the torque is the excitation's, open loop
    tau_offset = auto()
    imu_bias = auto()
    k = auto()
    t = auto()
    I_c = auto()
    theta_imu = auto()  # UNCOUPLED: leg angle from the ankle gyroscope
    torque_new = auto()  # ticks with a new torque value
    imu_new = auto()
    torque_age_max = auto()  # the oldest value each had to use, s
    imu_age_max = auto()
    switches = auto()  # I_c switches done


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
def freshness(L, age_tau, age_imu):
    """Count the ticks with a new torque and IMU value, keep the oldest each had to use."""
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
    tq_old = coupled and age_tau > f[TORQUE_MAX_AGE]
    if (tq_old or age_imu > f[IMU_MAX_AGE]) and f[TRIP_CODE] == 0.0:
        which, age = (1.0, age_tau) if tq_old else (2.0, age_imu)
        trip(f, SENSOR_STALE, t, age_tau * 1e3, age_imu * 1e3, which, age, 0.0)


@njit(inline=True)
def control_tick(L, sw, swk, ex, c, adm, lp, f, ebuf, p, plp, ts, tbuf, sensed, ages, dt, row):
    """One control period once the sensors are read (``sensed``, ``ages``): I_c schedule,
    controller, safety, cross-check, task; writes the sample's first 15 channels to ``row``
    and returns the torque to send. Every rig runs it: the real one from Python, around its
    CAN I/O; the simulated one inside the compiled :func:`run`. ``dt``: the period that
    really passed (real time) or the trial's (simulated time)."""
    k = int(L[Trial.k])
    t = k * L[Trial.dt]
    j = int(L[Trial.switches])
    if j < sw.shape[0] and t >= sw[j, 0] - 1e-9:  # a scheduled I_c switch
        L[Trial.I_c] = sw[j, 1]
        swk[j] = k
        L[Trial.switches] = j + 1
    theta, gyro = sensed[THETA], sensed[GYRO]
    tau_s, acc = sensed[TAU_S] - L[Trial.tau_offset], sensed[ACC] - L[Trial.imu_bias]
    freshness(L, ages[AGE_TAU], ages[AGE_IMU])
    coupled, excited = L[Trial.coupled] != 0.0, L[Trial.excited] != 0.0
    sensor_stale(f, t, coupled, ages[AGE_TAU], ages[AGE_IMU])
    has_theta = ages[AGE_POS] == 0.0  # none new this tick: the observer predicts only
    if excited:  # commissioning: open loop, the observer told what was sent
        ctl.correct(c, theta, has_theta)
        tau, omega, tau_ic = (ex[k] if k < ex.shape[0] else 0.0), c[Ctl.omega_hat], 0.0
    elif coupled:
        c[Ctl.I_c] = L[Trial.I_c]
        tau = ctl.step(c, adm, lp, theta, has_theta, tau_s, acc)
        omega, tau_ic = c[Ctl.omega_hat], c[Ctl.tau_ic]
    else:  # UNCOUPLED: the drive stays off; the IMU on the ankle measures the leg
        tau, omega, tau_ic = 0.0, gyro, 0.0
        # angle by integrating the gyro, leaking toward 0 with a 20 s time constant so that
        # bias cannot drift it away (the leg hangs at 0 on average)
        L[Trial.theta_imu] += dt * (gyro - L[Trial.theta_imu] / UNCOUPLED_LEAK_S)
        theta = L[Trial.theta_imu]
    sent = safety_check(f, ebuf, t, tau, theta, omega, tau_s, tau_ic, dt)
    if excited:
        ctl.predict(c, sent, tau_s)
    elif sent != tau and coupled:
        ctl.resync(c, adm)
    tau = sent
    if coupled and not excited:  # no new angle this tick: the observer's prediction
        cross_check(f, p, plp, t, theta if has_theta else c[Ctl.theta_hat], acc, tau_s, tau)
    Om = taskmath.task_step(ts, tbuf, omega)
    L[Trial.k] = k + 1
    L[Trial.t] = t
    row[0], row[1], row[2], row[3], row[4], row[5], row[6] = (t, theta, omega, acc, tau_s, tau,
                                                              tau_ic)
    row[7], row[8], row[9] = L[Trial.I_c], Om, ts[Task.x_ref]
    row[10], row[11] = ts[Task.x_h], ts[Task.e_x]
    row[12], row[13], row[14] = adm[Adm.theta], f[FLAGS], dt
    return tau


@njit(inline=True)
def tick(L, sw, swk, ex, c, adm, lp, m, r, s, vis, g_buf, g_i, gs_buf, gs_i, f, ebuf, p, plp,
         ts, tbuf, sensed, ages, row):
    """A tick of the simulated rig in simulated time: its sensors, :func:`control_tick`, the
    torque sent, the cursors shown, the world advanced."""
    rig.read(r, m, g_buf, g_i, sensed)
    rig.ages(r, ages)
    tau = control_tick(L, sw, swk, ex, c, adm, lp, f, ebuf, p, plp, ts, tbuf, sensed, ages,
                       L[Trial.dt], row)
    rig.write(r, tau)
    rig.show(r, ts[Task.e_x], row[8], ts[Task.Omega_ref])
    rig.advance(r, m, s, vis, gs_buf, gs_i)
    row[15] = r[Rig.tau_cmd]  # tau_drive: the simulated drive delivers what it is told


@njit
def run(until, stop_every, L, sw, swk, ex, c, adm, lp, m, r, s, vis, g_buf, g_i, gs_buf, gs_i,
        f, ebuf, p, plp, ts, tbuf, sensed, ages, out):
    """Ticks until tick ``until`` (exclusive) or a trip; sample k goes to ``out[k]``. With
    ``stop_every`` > 0 it also stops at the first multiple of it after the subject reported
    difficulty (where the plain worker, looking every ``stop_every`` ticks, would see it)."""
    while L[Trial.k] < until:
        tick(L, sw, swk, ex, c, adm, lp, m, r, s, vis, g_buf, g_i, gs_buf, gs_i, f, ebuf, p, plp,
             ts, tbuf, sensed, ages, out[int(L[Trial.k])])
        if f[TRIP_CODE] != 0.0:
            break
        if stop_every > 0 and s[Subj.difficulty] != 0.0 and int(L[Trial.k]) % stop_every == 0:
            break
