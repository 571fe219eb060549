"""Torque and work of the exoskeleton and of the muscles, per trial (the paper's §4.2 and §4.4
name them as what its next experiments must measure; docs/data.md, "Work and torque").

Signs: θ > 0 is knee extension; a torque is positive when it extends. ``tau_s`` is the torque
the user side (brace and arm) applies to the drive at the torque sensor, so the drive does
``-tau_s·ω`` of power on the arm-and-leg, and the exoskeleton's work on the leg is

* at the sensor (port S), ``W_exo = -∫ τ_s ω dt``: from the logged signals alone;
* at the brace (port P), ``W_exo_P = -∫ τ_b ω dt`` with the brace torque from the arm's model
  ``τ_b = τ_s + I_arm θ̈ + b_arm ω + k_arm sin θ``: what reaches the leg (the arm's own kinetic
  and potential energy and its damping taken out).

The compensator's torque ``τ_ic = -I_c a_f`` (a_f: θ̈ low-passed by H_lo, §2.2.3) does
``W_ic = ∫ τ_ic ω dt``. Were a_f = θ̈ exactly, that would be ``-I_c Δ(ω²/2)``: an inertia, which
stores and returns energy and does no net work. What is left is the work of the negative damping
that the filter's lag makes of it (Figure 4's negative real part): per segment of constant I_c,
``W_nd = W_ic + I_c Δ(ω²/2)``.

The muscles' torque by inverse dynamics of the leg on the arm, with the leg model
``(I_h, b_h, k_h, k_grav)`` the session recorded (:data:`exotrial.session.leg.LEG_KEY` in its
manifest) and the knee's anatomical range (:data:`~exotrial.control.params.KNEE_EXTENSION_LIMIT`):
``τ_mus = I_h θ̈_h + b_h ω_h + k_h θ_h + k_grav sin θ_h - τ_lim(θ_h) + τ_b``, and
``W_mus = ∫ τ_mus ω_h dt``. The leg's angle θ_h is the arm's plus the brace's give:
``k_b δ + b_b δ̇ = τ_b``, ``θ_h = θ + δ`` (a brace taken as rigid, ``brace_k`` None: θ_h = θ,
which puts the 6-10 Hz leg-brace mode into τ_mus).

θ̈ is ω differentiated by a Savitzky-Golay filter (cubic, :data:`DIFF_WINDOW_S`); τ_mus is
then low-passed (:data:`TORQUE_LOWPASS_HZ`, zero phase), the usual practice of inverse dynamics
in biomechanics (Winter 2009, ch. 2-3): differentiation amplifies the sensors' noise far above
the leg's own frequencies (a swing is 0.5-2 Hz). Against the simulated subject's own torque
(tests/test_work.py) the error is within :data:`STATED_TORQUE_ERROR` of its RMS and the work
within :data:`STATED_WORK_ERROR_J`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy import signal

from ..control.params import K_LIMIT, KNEE_EXTENSION_LIMIT, KNEE_FLEXION_LIMIT

#: s: the Savitzky-Golay window of the differentiation (ours: 51 ms passes the swing's first
#: harmonics untouched and takes out the encoder's quantisation steps)
DIFF_WINDOW_S = 0.051
#: Hz: the torques' zero-phase low-pass (4th-order Butterworth; Winter's 6 Hz for gait: it
#: passes a sprint's swing and its second harmonic, and stops the leg-brace mode's 6-10 Hz)
TORQUE_LOWPASS_HZ = 6.0
#: the inverse dynamics' stated accuracy against the simulated truth, both low-passed alike:
#: the RMS of τ_mus's error as a share of τ_mus's RMS, per coupled trial, and the error of
#: W_mus (J) beyond 3 % of it (measured: docs/data.md, "Work and torque")
STATED_TORQUE_ERROR = 0.20
STATED_WORK_ERROR_J = 0.25
NAN = math.nan

#: the per-trial columns this module adds (trials.csv), and their units
WORK_COLUMNS = {
    "W_exo": "J", "W_exo_pos": "J", "W_exo_neg": "J", "W_exo_tr": "J", "W_exo_ss": "J",
    "W_exo_P": "J", "W_ic": "J", "W_nd": "J", "W_mus": "J", "W_mus_pos": "J",
    "W_mus_neg": "J", "W_mus_tr": "J", "W_mus_ss": "J", "tau_exo_rms": "N m",
    "tau_mus_rms": "N m"}


@dataclass(frozen=True)
class Body:
    """What inverse dynamics needs: the arm's model (the rig file's ``drive:``, identified by
    ``exotrial-rig identify``) and the subject's leg model (the session's)."""

    I_arm: float
    b_arm: float
    k_arm: float
    I_h: float
    b_h: float
    k_h: float
    k_grav: float
    brace_k: float | None = None  # N·m/rad; None: a rigid brace
    brace_b: float = 0.0

    @classmethod
    def from_manifest(cls, manifest: dict) -> Body | None:
        """The body a session's manifest recorded; None when it lacks the arm or the leg."""
        drive = (manifest.get("rig") or {}).get("drive") or {}
        leg = manifest.get("leg_model") or {}
        try:
            return cls(I_arm=float(drive["I_arm"]), b_arm=float(drive["b_arm"]),
                       k_arm=float(drive["k_arm"]), I_h=float(leg["I_h"]),
                       b_h=float(leg["b_h"]), k_h=float(leg["k_h"]),
                       k_grav=float(leg["k_grav"]),
                       brace_k=None if leg.get("brace_k") is None else float(leg["brace_k"]),
                       brace_b=float(leg.get("brace_b") or 0.0))
        except (KeyError, TypeError, ValueError):
            return None


def lowpass(x: np.ndarray, dt: float, hz: float = TORQUE_LOWPASS_HZ) -> np.ndarray:
    """Zero-phase 4th-order Butterworth low-pass (a trial too short to filter is returned)."""
    sos = signal.butter(2, hz, fs=1.0 / dt, output="sos")  # 2nd order, run twice: 4th
    return signal.sosfiltfilt(sos, x) if len(x) > 30 else np.asarray(x, dtype=float)


def _savgol(x: np.ndarray, dt: float, deriv: int) -> np.ndarray:
    n = int(round(DIFF_WINDOW_S / dt)) | 1
    if len(x) <= n:
        if deriv == 0:
            return np.asarray(x, dtype=float)
        return np.gradient(x, dt) if len(x) > 1 else np.zeros_like(x)
    return signal.savgol_filter(x, n, 3, deriv=deriv, delta=dt)


def acceleration(omega: np.ndarray, dt: float) -> np.ndarray:
    """θ̈ from ω: a cubic Savitzky-Golay derivative over :data:`DIFF_WINDOW_S`."""
    return _savgol(omega, dt, 1)


def smooth(x: np.ndarray, dt: float) -> np.ndarray:
    """``x`` through the same cubic Savitzky-Golay window, so it stays aligned with θ̈."""
    return _savgol(x, dt, 0)


def brace_torque(ch: dict, body: Body, acc: np.ndarray) -> np.ndarray:
    """τ_b = τ_s + I_arm θ̈ + b_arm ω + k_arm sin θ: the torque at the brace (port P)."""
    return ch["tau_s"] + body.I_arm * acc + body.b_arm * ch["omega"] + \
        body.k_arm * np.sin(ch["theta"])


def brace_give(tau_b: np.ndarray, body: Body, dt: float) -> np.ndarray:
    """δ = θ_h - θ from ``k_b δ + b_b δ̇ = τ_b`` (exact for τ_b held over each sample; zeros
    for a rigid brace)."""
    if body.brace_k is None:
        return np.zeros_like(tau_b)
    if body.brace_b <= 0.0:
        return tau_b / body.brace_k
    pole = math.exp(-body.brace_k / body.brace_b * dt)
    return signal.lfilter([(1.0 - pole) / body.brace_k], [1.0, -pole], tau_b)


def limit_torque(th_h: np.ndarray) -> np.ndarray:
    """The knee's end stops' passive torque beyond its anatomical range (control/params.py)."""
    return -K_LIMIT * (np.maximum(th_h - KNEE_EXTENSION_LIMIT, 0.0)
                       + np.minimum(th_h - KNEE_FLEXION_LIMIT, 0.0))


@dataclass(frozen=True)
class InverseDynamics:
    """One trial's inverse dynamics: the brace's torque (port P), the leg's motion and the
    muscles' torque, each low-passed (the module docstring)."""

    tau_b: np.ndarray
    omega_h: np.ndarray
    tau_mus: np.ndarray


def inverse_dynamics(ch: dict, body: Body, dt: float) -> InverseDynamics:
    """τ_mus = I_h θ̈_h + b_h ω_h + k_h θ_h + k_grav sin θ_h - τ_lim(θ_h) + τ_b (docstring)."""
    th = ch["theta"]
    om = smooth(ch["omega"], dt)
    tau_b = brace_torque({**ch, "omega": om}, body, acceleration(ch["omega"], dt))
    delta = brace_give(tau_b, body, dt)
    th_h, om_h = th + delta, om + np.gradient(delta, dt) if len(delta) > 1 else om
    tau_mus = body.I_h * acceleration(om_h, dt) + body.b_h * om_h + body.k_h * th_h + \
        body.k_grav * np.sin(th_h) - limit_torque(th_h) + tau_b
    return InverseDynamics(tau_b=lowpass(tau_b, dt), omega_h=lowpass(om_h, dt),
                           tau_mus=lowpass(tau_mus, dt))


def muscle_torque(ch: dict, body: Body, dt: float) -> np.ndarray:
    """The muscles' torque about the knee, N·m (:func:`inverse_dynamics`)."""
    return inverse_dynamics(ch, body, dt).tau_mus


def work(power: np.ndarray, t: np.ndarray, mask: np.ndarray | None = None) -> float:
    """∫ power dt (trapezoidal) over the samples ``mask`` selects, J."""
    if mask is not None:
        power, t = power[mask], t[mask]
    return float(np.trapezoid(power, t)) if len(t) > 1 else NAN


def negative_damping_work(ch: dict) -> tuple[float, float]:
    """(W_ic, W_nd): the compensator's work and its negative damping's, summed over the
    segments of constant I_c (the module docstring)."""
    t, om, tau_ic, ic = ch["t"], ch["omega"], ch["tau_ic"], ch["I_c"]
    if len(t) < 2:
        return NAN, NAN
    edges = np.flatnonzero(np.diff(ic) != 0.0) + 1
    w_ic = w_nd = 0.0
    for a, b in zip(np.r_[0, edges], np.r_[edges, len(t)], strict=True):
        if b - a < 2:
            continue
        seg = slice(a, b)
        w = float(np.trapezoid(tau_ic[seg] * om[seg], t[seg]))
        w_ic += w
        w_nd += w + ic[a] * (om[b - 1] ** 2 - om[a] ** 2) / 2.0
    return w_ic, w_nd


def trial_work(ch: dict, dt: float, body: Body | None, t_c: float | None,
               coupled: bool) -> dict:
    """Every column of :data:`WORK_COLUMNS` for one trial (NaN where it cannot be had: an
    uncoupled trial has no exoskeleton on the leg; no body model, no muscle torque)."""
    row = dict.fromkeys(WORK_COLUMNS, NAN)
    t = ch["t"]
    if not coupled or len(t) < 3:
        return row
    tau_s = lowpass(ch["tau_s"], dt)
    p_exo = -tau_s * ch["omega"]
    tr = t <= t_c if t_c is not None and math.isfinite(t_c) else None
    row.update(W_exo=work(p_exo, t), W_exo_pos=work(np.maximum(p_exo, 0.0), t),
               W_exo_neg=work(np.minimum(p_exo, 0.0), t),
               tau_exo_rms=float(np.sqrt(np.mean(tau_s ** 2))))
    row["W_ic"], row["W_nd"] = negative_damping_work(ch)
    if tr is not None:
        row.update(W_exo_tr=work(p_exo, t, tr), W_exo_ss=work(p_exo, t, ~tr))
    if body is None:
        return row
    inv = inverse_dynamics(ch, body, dt)
    row["W_exo_P"] = work(-inv.tau_b * inv.omega_h, t)
    p_mus = inv.tau_mus * inv.omega_h
    row.update(W_mus=work(p_mus, t), W_mus_pos=work(np.maximum(p_mus, 0.0), t),
               W_mus_neg=work(np.minimum(p_mus, 0.0), t),
               tau_mus_rms=float(np.sqrt(np.mean(inv.tau_mus ** 2))))
    if tr is not None:
        row.update(W_mus_tr=work(p_mus, t, tr), W_mus_ss=work(p_mus, t, ~tr))
    return row
