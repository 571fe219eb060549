"""The simulated world's tick compiled: mechanics, sensors and the simulated subject.

Plain references: :class:`~exotrial.sim.plant.Mechanics`, :class:`~exotrial.sim.rig.SimRig`
(read, write, show, advance) and :class:`~exotrial.sim.subject.Subject`. Each array is indexed
by the names below; every function mirrors its reference operation for operation. Noise comes
from the same pre-drawn blocks as :class:`~exotrial.sim.noise.Gauss` (``g`` = (buffer, index)).
"""

from __future__ import annotations

import math

import numpy as np

from ..jit.compiler import njit
from ..sim.plant import K_LIMIT, KNEE_EXTENSION_LIMIT, KNEE_FLEXION_LIMIT
from ..sim.subject import (
    B_HAT_MAX,
    CC_DRIVE_FULL,
    DRIVE_LEAD,
    DRIVE_PER_DAMPING,
    I_HAT_MAX,
    I_HAT_MIN,
    LEARN_FROM,
    PERCEIVE_EVERY,
)

# mechanics: parameters, then state
(K_T, B_T, K_B, B_B, K_ARM, B_ARM, BM_MOT, J_M, J_OUT, I_ARM, I_H, B_H, K_H, K_GRAV, COUPLED,
 SUBSTEPS, TH_M, OM_M, TH, OM, TH_H, OM_H, ACC, ACC_H, TAU_S, TAU_B) = range(26)
MECH_SIZE = 26
# rig: parameters, then state
(DT, Q, ENC_GAIN, IMU_EVERY, IMU_BIAS, IMU_NOISE, GYRO_NOISE, IMU_GAIN, TORQUE_GAIN,
 TORQUE_NOISE, SUBJECT_EVERY, K, ACC_HELD, GYRO_HELD, TAU_CMD, ENABLED, TAU_MUS, SCR_E,
 SCR_OM, SCR_REF, TORQUE_T, IMU_T, TAU_S_HELD, AX_TH, AX_OM, ACTIVE) = range(26)
RIG_SIZE = 26
# subject: parameters, then state
(A_MAX, A_BRAKE, V_MAX, W, OM_COMFORT, K_E, K_P, K_I, NOISE, BRAKE_TH, A_COMFORT, PROP_TAU,
 K_CC, B_CC, CC_SHARE, CC_S, LEARN_S, TAU_C, LEAD_SHARE, LEG_B, LEG_KG, LEG_KH, S_DT, EFFORT,
 INTEG, TAU, NOISE_STATE, PROP_MS, P_BRAKE_ALL, P_TOTAL_ALL, HARD_TIME, DIFFICULTY, VI,
 OM_REF_SEEN, S_T, TICK, COCON, SPRINT, I_HAT, B_HAT, OM_PREV, TOT_PREV, SPRINTING) = range(43)
SUBJECT_SIZE = 43


@njit(inline=True)
def gauss(buf, gi, mu, sigma):
    """:meth:`Gauss.__call__` from the pre-drawn block (the caller makes sure it is long
    enough); ``gi`` is a one-element index array."""
    i = gi[0]
    gi[0] = i + 1
    return mu + sigma * buf[i]


@njit(inline=True)
def leg_passive_torque(m, th_h, om_h):
    """:func:`~exotrial.sim.plant.leg_passive_torque`."""
    tau = -m[B_H] * om_h - m[K_H] * th_h - m[K_GRAV] * math.sin(th_h)
    if th_h > KNEE_EXTENSION_LIMIT:
        tau -= K_LIMIT * (th_h - KNEE_EXTENSION_LIMIT)
    elif th_h < KNEE_FLEXION_LIMIT:
        tau -= K_LIMIT * (th_h - KNEE_FLEXION_LIMIT)
    return tau


@njit(inline=True)
def mech_step(m, tau_m, tau_mus, dt):
    """:meth:`Mechanics.step`: multi-rate semi-implicit Euler (drive in substeps, leg once)."""
    n = int(m[SUBSTEPS])
    h = dt / n
    if m[COUPLED] == 0.0:
        th_h, om_h, acc_h = m[TH_H], m[OM_H], 0.0
        for _ in range(n):
            acc_h = (tau_mus + leg_passive_torque(m, th_h, om_h)) / m[I_H]
            om_h += h * acc_h
            th_h += h * om_h
        m[TH_H], m[OM_H], m[ACC_H] = th_h, om_h, acc_h
        m[TAU_B] = m[TAU_S] = 0.0
        return
    k_t, b_t, k_b, b_b = m[K_T], m[B_T], m[K_B], m[B_B]
    k_arm, b_arm, b_m = m[K_ARM], m[B_ARM], m[BM_MOT]
    inv_J_m, inv_J_out, inv_I_h = 1.0 / m[J_M], 1.0 / m[J_OUT], 1.0 / m[I_H]
    th_m, om_m, th, om = m[TH_M], m[OM_M], m[TH], m[OM]
    th_h0, om_h0 = m[TH_H], m[OM_H]
    th0, s0, c0 = th, math.sin(th), math.cos(th)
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
    leg = leg_passive_torque(m, th_h0, om_h0)
    acc_h = (tau_mus - sum_tau_b / n + leg) * inv_I_h
    om_h = om_h0 + dt * acc_h
    th_h = th_h0 + dt * om_h
    m[TH_M], m[OM_M], m[TH], m[OM] = th_m, om_m, th, om
    m[TH_H], m[OM_H] = th_h, om_h
    m[ACC], m[ACC_H], m[TAU_B] = acc, acc_h, tau_b
    m[TAU_S] = tau_b - b_arm * om - grav - m[I_ARM] * acc


@njit(inline=True)
def rig_read(r, m, g_buf, g_i, out):
    """:meth:`SimRig.read` without injected drops or drifts: ``out`` = (θ, τ_s, acc, gyro)."""
    k = int(r[K])
    t = k * r[DT]
    if k % int(r[IMU_EVERY]) == 0:
        r[IMU_T] = t
        if m[COUPLED] != 0.0:
            acc = m[ACC] + r[IMU_BIAS] + gauss(g_buf, g_i, 0.0, r[IMU_NOISE])
            r[GYRO_HELD] = m[OM] + gauss(g_buf, g_i, 0.0, r[GYRO_NOISE])
            r[AX_TH], r[AX_OM] = m[TH], m[OM]
        else:
            acc = m[ACC_H] + r[IMU_BIAS] + gauss(g_buf, g_i, 0.0, r[IMU_NOISE])
            r[GYRO_HELD] = m[OM_H] + gauss(g_buf, g_i, 0.0, r[GYRO_NOISE])
            r[AX_TH], r[AX_OM] = m[TH_H], m[OM_H]
        r[ACC_HELD] = r[IMU_GAIN] * (acc + 0.0)
    q = r[Q]
    out[0] = np.rint(r[ENC_GAIN] * m[TH] / q) * q
    r[TORQUE_T] = t
    if m[COUPLED] != 0.0:
        r[TAU_S_HELD] = r[TORQUE_GAIN] * (m[TAU_S] + gauss(g_buf, g_i, 0.0, r[TORQUE_NOISE])
                                          + 0.0)
    else:
        r[TAU_S_HELD] = 0.0
    out[1], out[2], out[3] = r[TAU_S_HELD], r[ACC_HELD], r[GYRO_HELD]


@njit(inline=True)
def subject_see(s, vis, e_x, cursor_speed, target_speed):
    """:meth:`Subject.see`: the screen now, acted on after the visual delay."""
    vi = int(s[VI])
    vis[vi, 0], vis[vi, 1] = e_x, cursor_speed
    s[VI] = (vi + 1) % vis.shape[0]
    s[OM_REF_SEEN] = target_speed


@njit(inline=True)
def drive_needed(s, speed):
    """:meth:`Subject._drive_needed`."""
    return max(0.0, DRIVE_PER_DAMPING * s[B_HAT] * speed)


@njit(inline=True)
def end_sprint_near_contact(s, e_seen, closing):
    """:meth:`Subject._end_sprint_near_contact`."""
    if closing > 0.0 and e_seen < s[TAU_C] * closing:
        s[SPRINTING] = 0.0
        s[INTEG] = drive_needed(s, s[OM_REF_SEEN]) / s[K_I]


@njit(inline=True)
def subject_speed_error(s, vis, speed):
    """:meth:`Subject._speed_error`."""
    if s[SPRINT] == 0.0:
        return s[OM_COMFORT] - speed
    vi = int(s[VI])
    e_seen = vis[vi, 0]
    if s[SPRINTING] != 0.0:
        end_sprint_near_contact(s, e_seen, vis[vi, 1] - s[OM_REF_SEEN])
    gap = e_seen if e_seen > 0.0 else s[LEAD_SHARE] * e_seen
    return s[OM_REF_SEEN] + s[K_E] * gap - speed


@njit(inline=True)
def subject_drive(s, err):
    """:meth:`Subject._drive`."""
    if s[SPRINTING] != 0.0:
        return s[A_MAX]
    s[INTEG] = max(0.0, s[INTEG] + s[S_DT] * err)
    a = s[K_P] * err + s[K_I] * s[INTEG]
    if a > s[A_MAX]:
        a, s[INTEG] = s[A_MAX], min(s[INTEG], s[A_MAX] / s[K_I])
    return max(a, -s[A_BRAKE])


@njit(inline=True)
def subject_step(s, vis, g_buf, g_i, theta, omega):
    """:meth:`Subject.step`: muscle torque for the next tick (the strap force is not used)."""
    dt = s[S_DT]
    s[PROP_MS] += (dt / s[PROP_TAU]) * (omega * omega - s[PROP_MS])
    speed = math.sqrt(s[PROP_MS])
    a = subject_drive(s, subject_speed_error(s, vis, speed))
    s[EFFORT] = a
    w2 = (s[LEG_KG] + s[LEG_KH]) / s[I_HAT]
    lead = DRIVE_LEAD * min(1.0, max(0.0, a) / s[A_MAX]) * math.sqrt(w2)
    th_ = math.tanh((omega - lead * theta) / s[W])
    sgn = -1.0 if theta > 0.02 else 1.0
    cmd = a * (th_ + (1.0 - abs(th_)) * sgn)
    if cmd * omega > 0:
        cmd *= max(0.0, 1.0 - abs(omega) / s[V_MAX])
        if theta * omega > 0:
            cmd *= max(0.0, 1.0 - max(0.0, abs(theta) - s[A_COMFORT]) / 0.3)
    s[NOISE_STATE] += 0.1 * (gauss(g_buf, g_i, 0.0, 1.0) - s[NOISE_STATE])
    cmd *= 1.0 + s[NOISE] * 3.0 * s[NOISE_STATE]
    s[TAU] += (dt / 0.04) * (cmd - s[TAU])
    c = s[COCON] * min(1.0, max(0.0, a) / (CC_DRIVE_FULL * s[A_MAX]))
    total = s[TAU] - c * (s[B_CC] * omega + s[K_CC] * theta)
    subject_learn(s, theta, omega, w2)
    s[OM_PREV], s[TOT_PREV] = omega, total
    s[TICK] += 1.0
    if s[TICK] >= PERCEIVE_EVERY:
        s[TICK] = 0.0
        perceive_difficulty(s, omega, total, PERCEIVE_EVERY * dt)
    return total


@njit(inline=True)
def subject_learn(s, theta, omega, w2):
    """:meth:`Subject._learn`: the internal model's felt inertia and damping."""
    if s[PROP_MS] < LEARN_FROM:
        return
    acc = (omega - s[OM_PREV]) / s[S_DT]
    r = s[TOT_PREV] - (s[I_HAT] * acc + s[B_HAT] * omega + s[LEG_KG] * math.sin(theta)
                       + s[LEG_KH] * theta)
    k = s[S_DT] / s[LEARN_S]
    s[I_HAT] = min(I_HAT_MAX, max(I_HAT_MIN, s[I_HAT] + k * r * acc / (w2 * s[PROP_MS] + 1.0)))
    s[B_HAT] = min(B_HAT_MAX, max(-B_HAT_MAX, s[B_HAT] + k * r * omega / (s[PROP_MS] + 0.1)))


@njit(inline=True)
def perceive_difficulty(s, omega, total, dt):
    """:meth:`Subject._perceive_difficulty`: co-contraction, the braking share, the report."""
    k = dt / 2.0
    s[S_T] += dt
    power_all = total * omega
    s[P_BRAKE_ALL] += k * (max(0.0, -power_all) - s[P_BRAKE_ALL])
    s[P_TOTAL_ALL] += k * (abs(power_all) - s[P_TOTAL_ALL])
    felt = s[P_BRAKE_ALL] / s[P_TOTAL_ALL] if s[P_TOTAL_ALL] > 1e-3 else 0.0
    lost = max(0.0, s[LEG_B] - s[B_HAT])
    target = min(1.0, s[CC_SHARE] * lost / s[B_CC]) if s[B_CC] > 0.0 else 0.0
    s[COCON] += (dt / s[CC_S]) * (target - s[COCON])
    hard = s[S_T] > 5.0 and felt > s[BRAKE_TH]
    s[HARD_TIME] = s[HARD_TIME] + dt if hard else 0.0
    if s[HARD_TIME] >= 1.0:
        s[DIFFICULTY] = 1.0


@njit(inline=True)
def rig_advance(r, m, s, vis, gs_buf, gs_i):
    """:meth:`SimRig.advance`: the subject looks and acts every few ticks, the mechanics move."""
    if int(r[K]) % int(r[SUBJECT_EVERY]) == 0 and r[ACTIVE] != 0.0:
        subject_see(s, vis, r[SCR_E], r[SCR_OM], r[SCR_REF])
        r[TAU_MUS] = subject_step(s, vis, gs_buf, gs_i, m[TH_H], m[OM_H])
    mech_step(m, r[TAU_CMD], r[TAU_MUS], r[DT])
    r[K] += 1.0
