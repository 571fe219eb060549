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


class Saf(Layout):
    """The safety's state: its limits (set from SafetyLimits), then the trip kept and what
    the checks carry from tick to tick."""

    TORQUE_LIMIT = auto()
    ANGLE_MIN = auto()
    ANGLE_MAX = auto()
    VEL_LIMIT = auto()
    E_BUDGET = auto()
    OSC_RMS = auto()
    STALE_S = auto()
    STALE_TORQUE = auto()
    HARD_MARGIN = auto()
    A_OSC = auto()
    K_OSC = auto()
    TORQUE_MAX_AGE = auto()
    IMU_MAX_AGE = auto()
    IMU_DISAGREE = auto()
    TORQUE_DISAGREE = auto()
    PLAUS_FOR = auto()
    TRIP_CODE = auto()  # the first trip: its code (0: none), time and up to five values
    TRIP_T = auto()
    TV0 = auto()
    TV1 = auto()
    TV2 = auto()
    TV3 = auto()
    TV4 = auto()
    FLAGS = auto()  # every trip's and limit's bit (trips.py)
    HOLD_ZERO = auto()  # the worker's controlled end: send zero
    E_I = auto()
    E_SUM = auto()
    LP_S = auto()
    OSC_MS = auto()
    PEAK_E = auto()
    PEAK_OSC = auto()
    LAST_THETA = auto()
    SAME_S = auto()


class Plaus(Layout):
    """The sensors' cross-check: its constants, then the angle history, the last torques, the
    ticks over each limit, the peaks and the errors now."""

    P_DT = auto()
    P_JD = auto()
    P_BM = auto()
    P_TH2 = auto()
    P_TH1 = auto()
    P_PREV_S = auto()
    P_PREV_C = auto()
    P_OVER_IMU = auto()
    P_OVER_TQ = auto()
    P_PEAK_IMU = auto()
    P_PEAK_TQ = auto()
    P_IMU_ERR = auto()
    P_TQ_ERR = auto()


N_CHANNELS = len(CHANNELS)  # frozen by numba as a constant
UNCOUPLED_LEAK_S = 20.0  # the gyro-integrated UNCOUPLED angle leaks toward 0 with this, s
#: the sensors' reading of one tick, and how old each value is (s; 0: new this tick)
THETA, TAU_S, ACC, GYRO = range(4)
AGE_TAU, AGE_IMU, AGE_POS = range(3)


class Trial(Layout):
    """One trial's state: its constants, then the tick count, the I_c in force, the
    UNCOUPLED angle, the sensors' freshness and how many I_c switches are done."""

    dt = auto()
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
    if f[Saf.TRIP_CODE] == 0.0:
        f[Saf.TRIP_CODE], f[Saf.TRIP_T] = code, t
        f[Saf.TV0], f[Saf.TV1], f[Saf.TV2], f[Saf.TV3], f[Saf.TV4] = v0, v1, v2, v3, v4
    f[Saf.FLAGS] = int(f[Saf.FLAGS]) | code


@njit(inline=True)
def safety_check(f, ebuf, t, tau, theta, omega, tau_s, tau_ic, dt):
    """:meth:`Safety.check`: the torque that may be sent (0 once tripped)."""
    f[Saf.FLAGS] = int(f[Saf.FLAGS]) & ~(ANGLE_LIMIT | SATURATED)
    if not math.isfinite(tau + theta + omega + tau_s):
        trip(f, NONFINITE, t, tau, theta, omega, tau_s, 0.0)
        return 0.0
    if abs(omega) > f[Saf.VEL_LIMIT]:
        trip(f, VELOCITY, t, omega, 0.0, 0.0, 0.0, 0.0)
    if abs(tau_s) > 2 * f[Saf.TORQUE_LIMIT] or abs(theta) > math.pi:
        trip(f, SENSOR, t, tau_s, theta, 0.0, 0.0, 0.0)
    margin = f[Saf.HARD_MARGIN]
    if theta > f[Saf.ANGLE_MAX] + margin or theta < f[Saf.ANGLE_MIN] - margin:
        trip(f, ANGLE_HARD, t, theta, 0.0, 0.0, 0.0, 0.0)
    f[Saf.SAME_S] = f[Saf.SAME_S] + dt if theta == f[Saf.LAST_THETA] else 0.0
    f[Saf.LAST_THETA] = theta
    if f[Saf.SAME_S] >= f[Saf.STALE_S] and abs(tau) > f[Saf.STALE_TORQUE]:
        trip(f, STALE, t, tau, f[Saf.SAME_S], 0.0, 0.0, 0.0)
    e = tau_ic * omega * dt  # passivity observer over a sliding window
    i = int(f[Saf.E_I])
    f[Saf.E_SUM] += e - ebuf[i]
    ebuf[i] = e
    f[Saf.E_I] = (i + 1) % ebuf.shape[0]
    if f[Saf.E_SUM] > f[Saf.PEAK_E]:
        f[Saf.PEAK_E] = f[Saf.E_SUM]
    if f[Saf.E_SUM] > f[Saf.E_BUDGET]:
        trip(f, ENERGY, t, f[Saf.E_SUM], 0.0, 0.0, 0.0, 0.0)
    f[Saf.LP_S] += f[Saf.A_OSC] * (tau - f[Saf.LP_S])  # oscillation above the voluntary band
    hp = tau - f[Saf.LP_S]
    f[Saf.OSC_MS] += f[Saf.K_OSC] * (hp * hp - f[Saf.OSC_MS])
    if f[Saf.OSC_MS] > f[Saf.PEAK_OSC] ** 2:
        f[Saf.PEAK_OSC] = math.sqrt(f[Saf.OSC_MS])
    if f[Saf.OSC_MS] > f[Saf.OSC_RMS] ** 2:
        trip(f, OSCILLATION, t, math.sqrt(f[Saf.OSC_MS]), 0.0, 0.0, 0.0, 0.0)
    if f[Saf.TRIP_CODE] != 0.0 or f[Saf.HOLD_ZERO] != 0.0:
        return 0.0
    lim = f[Saf.TORQUE_LIMIT]
    if tau > lim:
        tau = lim
        f[Saf.FLAGS] = int(f[Saf.FLAGS]) | SATURATED
    elif tau < -lim:
        tau = -lim
        f[Saf.FLAGS] = int(f[Saf.FLAGS]) | SATURATED
    if (theta > f[Saf.ANGLE_MAX] and tau > 0) or (theta < f[Saf.ANGLE_MIN] and tau < 0):
        tau = 0.0
        f[Saf.FLAGS] = int(f[Saf.FLAGS]) | ANGLE_LIMIT
    return tau


@njit(inline=True)
def cross_check(f, p, plp, t, theta, acc, tau_s, tau_cmd):
    """:meth:`Plausibility.step` and :meth:`TrialLoop._cross_check`: trips
    SENSOR_IMPLAUSIBLE (values: the two errors, which one, the encoder's acceleration, ticks)."""
    dt = p[Plaus.P_DT]
    th2, th1 = p[Plaus.P_TH2], p[Plaus.P_TH1]
    p[Plaus.P_TH2], p[Plaus.P_TH1] = th1, theta
    d2 = (theta - 2.0 * th1 + th2) / (dt * dt)
    d1 = (theta - th2) / (2.0 * dt)
    tau_s_prev, tau_cmd_prev = p[Plaus.P_PREV_S], p[Plaus.P_PREV_C]
    p[Plaus.P_PREV_S], p[Plaus.P_PREV_C] = tau_s, tau_cmd
    a_enc = ctl.lowpass_step(plp[1], d2)
    imu_err = ctl.lowpass_step(plp[0], acc) - a_enc
    torque_err = ctl.lowpass_step(plp[2], tau_s_prev) - ctl.lowpass_step(
        plp[3], p[Plaus.P_JD] * d2 + p[Plaus.P_BM] * d1 - tau_cmd_prev)
    p[Plaus.P_IMU_ERR], p[Plaus.P_TQ_ERR] = imu_err, torque_err
    p[Plaus.P_PEAK_IMU] = max(p[Plaus.P_PEAK_IMU], abs(imu_err))
    p[Plaus.P_PEAK_TQ] = max(p[Plaus.P_PEAK_TQ], abs(torque_err))
    n = f[Saf.PLAUS_FOR] / dt
    p[Plaus.P_OVER_IMU] = p[Plaus.P_OVER_IMU] + 1 if abs(imu_err) > f[Saf.IMU_DISAGREE] else 0.0
    p[Plaus.P_OVER_TQ] = p[Plaus.P_OVER_TQ] + 1 if abs(torque_err) > f[Saf.TORQUE_DISAGREE] else 0.0
    if f[Saf.TRIP_CODE] != 0.0:
        return
    if p[Plaus.P_OVER_IMU] >= n:
        trip(f, SENSOR_IMPLAUSIBLE, t, imu_err, torque_err, 1.0, a_enc, p[Plaus.P_OVER_IMU])
    elif p[Plaus.P_OVER_TQ] >= n:
        trip(f, SENSOR_IMPLAUSIBLE, t, imu_err, torque_err, 2.0, a_enc, p[Plaus.P_OVER_TQ])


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
    tq_old = coupled and age_tau > f[Saf.TORQUE_MAX_AGE]
    if (tq_old or age_imu > f[Saf.IMU_MAX_AGE]) and f[Saf.TRIP_CODE] == 0.0:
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
    row[12], row[13], row[14] = adm[Adm.theta], f[Saf.FLAGS], dt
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
        if f[Saf.TRIP_CODE] != 0.0:
            break
        if stop_every > 0 and s[Subj.difficulty] != 0.0 and int(L[Trial.k]) % stop_every == 0:
            break
