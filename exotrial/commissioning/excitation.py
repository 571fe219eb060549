"""Bounded torque signals for commissioning, with nobody on the rig and the arm free.

* :func:`multisine`: the identification's excitation, a periodic Schroeder-phased multisine
  (low crest factor) on log-spaced lines of a 0.1 Hz grid from 0.1 to 10 Hz (the band the
  paper's arm model holds in, §2.2.1), repeated for whole periods so that each period's spectrum
  is leakage-free and periods can be averaged. Amplitude: the torque cap, lowered until the
  arm's predicted swing (from the rig file's model) stays within a share of the angle limits.
* :func:`pulses`: the sign-and-scale check's pulses, raised-cosine edges (no step into the
  cable mode), alternating in sign.
"""

from __future__ import annotations

import numpy as np

PERIOD_S = 10.0  # one multisine period: a 0.1 Hz line spacing
F_MIN_HZ, F_MAX_HZ, N_LINES = 0.1, 10.0, 24


def lines(f_min: float = F_MIN_HZ, f_max: float = F_MAX_HZ, n: int = N_LINES,
          period_s: float = PERIOD_S) -> np.ndarray:
    """Excited frequencies: log-spaced, each an integer multiple of 1/period (distinct)."""
    k = np.unique(np.round(np.geomspace(f_min * period_s, f_max * period_s, n)).astype(int))
    return k / period_s


def arm_response(freqs_hz: np.ndarray, I_arm: float, b_arm: float, k_arm: float) -> np.ndarray:
    """θ/τ of the free arm I θ̈ + b θ̇ + k θ = τ (k: gravity, linearised), rad/(N·m)."""
    w = 2 * np.pi * np.asarray(freqs_hz)
    return 1.0 / (-I_arm * w**2 + 1j * b_arm * w + k_arm)


def multisine(dt: float, periods: int, torque_cap: float, angle_budget: float,
              I_arm: float, b_arm: float, k_arm: float) -> tuple[np.ndarray, np.ndarray, float]:
    """(torque per tick, N·m; the excited lines, Hz; the predicted peak angle, rad).

    The first period settles the arm's transient and is left out of the fit; ``periods``
    more follow. The predicted swing uses the model's arm; ``angle_budget`` (rad) leaves
    room for the model to be wrong."""
    f = lines()
    n = round(PERIOD_S / dt)
    t = np.arange(n) * dt
    kk = np.arange(1, len(f) + 1)
    phase = -np.pi * kk * (kk - 1) / len(f)  # Schroeder: a crest factor near sqrt(2)
    one = np.sum(np.cos(2 * np.pi * f[:, None] * t[None, :] + phase[:, None]), axis=0)
    one *= torque_cap / np.max(np.abs(one))
    # the swing it causes, from the model (periodic steady state, via the spectrum)
    spec = np.fft.rfft(one)
    bins = np.round(f * PERIOD_S).astype(int)
    theta_spec = np.zeros_like(spec)
    theta_spec[bins] = spec[bins] * arm_response(f, I_arm, b_arm, k_arm)
    peak = float(np.max(np.abs(np.fft.irfft(theta_spec, n))))
    if peak > angle_budget:
        one *= angle_budget / peak
        peak = angle_budget
    ramp = np.ones(n)  # fade in over the first second of the settling period
    m = round(1.0 / dt)
    ramp[:m] = 0.5 - 0.5 * np.cos(np.pi * np.arange(m) / m)
    signal = np.concatenate([one * ramp] + [one] * periods + [np.zeros(round(0.5 / dt))])
    return signal, f, peak


def pulses(dt: float, amplitude: float, n: int = 4, on_s: float = 0.4, off_s: float = 0.6,
           edge_s: float = 0.05, rest_s: float = 2.0) -> tuple[np.ndarray, float]:
    """(torque per tick, N·m; the time the pulses start, s): ``rest_s`` of zero torque (the
    sensors' offsets), then ``n`` pulses of alternating sign."""
    edge = 0.5 - 0.5 * np.cos(np.pi * np.arange(round(edge_s / dt)) / round(edge_s / dt))
    flat = np.ones(round((on_s - 2 * edge_s) / dt))
    one = np.concatenate([edge, flat, edge[::-1], np.zeros(round(off_s / dt))])
    body = np.concatenate([amplitude * (1 if i % 2 == 0 else -1) * one for i in range(n)])
    return np.concatenate([np.zeros(round(rest_s / dt)), body]), rest_s
