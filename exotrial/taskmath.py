"""The sprint task's maths: the one definition of Omega_h, the cursors, e_x and t_c.

The worker (live cursors), the GUI (drawing them) and the analysis (re-computing them from the
recorded velocity) all use this module, so the three can never disagree.

Definitions (paper §2.3.1, §2.3.3):

* ``Omega_h(t)``: RMS of the leg's angular velocity over a trailing window of ``window_s``. The
  history before t = 0 counts as rest (zero velocity), so Omega_h starts at 0 and the subject's
  cursor has to be accelerated from standstill, as in the paper's task. The window is not given
  by the paper (protocol ``task.rms_window_s``, default 1 s).
* ``x_ref(t) = Omega_ref · t``; ``x_h(t) = ∫ Omega_h dt`` (trapezoidal rule); both in rad.
* ``e_x(t) = x_ref(t) − x_h(t)`` (eq. 8).
* ``t_c``: the first zero of e_x after it has become positive (eq. 9), linearly interpolated
  between samples; ``None`` if the subject never catches up.
"""

from __future__ import annotations

import math

import numpy as np


def window_samples(window_s: float, dt: float) -> int:
    """Number of samples in the RMS window (at least one)."""
    return max(1, round(window_s / dt))


class SprintTask:
    """Streaming sprint-task state, one :meth:`step` per sample (plain floats: 1 kHz loop)."""

    __slots__ = ("dt", "Omega_ref", "_buf", "_n", "_i", "_sumsq", "t", "Omega_h", "x_ref", "x_h",
                 "e_x", "t_c", "_was_positive", "_k")

    def __init__(self, Omega_ref: float, window_s: float, dt: float):
        self.dt = dt
        self.Omega_ref = Omega_ref
        self._n = window_samples(window_s, dt)
        self._buf = [0.0] * self._n
        self._i = 0
        self._sumsq = 0.0
        self._k = 0
        self.t = 0.0
        self.Omega_h = self.x_ref = self.x_h = self.e_x = 0.0
        self.t_c: float | None = None
        self._was_positive = False

    def step(self, omega: float) -> float:
        """Take the sample of angular velocity at the next time; return Omega_h."""
        w2 = omega * omega
        old = self._buf[self._i]
        self._buf[self._i] = w2
        self._i = (self._i + 1) % self._n
        self._sumsq += w2 - old
        if self._i == 0:  # re-sum once per window: no drift of the running sum
            self._sumsq = math.fsum(self._buf)
        prev_Omega, prev_e = self.Omega_h, self.e_x
        Omega = math.sqrt(max(self._sumsq, 0.0) / self._n)
        self.Omega_h = Omega
        if self._k > 0:
            self.x_h += 0.5 * self.dt * (prev_Omega + Omega)
        self.t = self._k * self.dt
        self._k += 1
        self.x_ref = self.Omega_ref * self.t
        e = self.x_ref - self.x_h
        self.e_x = e
        if self.t_c is None:
            if e > 0.0:
                self._was_positive = True
            elif self._was_positive:
                self.t_c = self.t - self.dt * e / (e - prev_e)  # e <= 0 < prev_e
        return Omega


def omega_h(omega: np.ndarray, dt: float, window_s: float) -> np.ndarray:
    """Vectorised Omega_h(t) of a whole trial (same definition as :class:`SprintTask`)."""
    n = window_samples(window_s, dt)
    w2 = np.asarray(omega, dtype=float) ** 2
    c = np.concatenate(([0.0], np.cumsum(w2)))
    k = np.arange(1, len(w2) + 1)
    sums = c[k] - c[np.maximum(k - n, 0)]
    return np.sqrt(np.maximum(sums, 0.0) / n)


def cursors(Omega_h: np.ndarray, Omega_ref: float, dt: float) -> tuple[np.ndarray, ...]:
    """(t, x_ref, x_h, e_x) from Omega_h(t) sampled at dt from t = 0."""
    Omega_h = np.asarray(Omega_h, dtype=float)
    t = np.arange(len(Omega_h)) * dt
    x_h = np.concatenate(([0.0], np.cumsum(0.5 * dt * (Omega_h[1:] + Omega_h[:-1]))))
    x_ref = Omega_ref * t
    return t, x_ref, x_h, x_ref - x_h


def time_to_zero_error(t: np.ndarray, e_x: np.ndarray) -> float | None:
    """t_c (eq. 9): first zero of e_x after it has been positive; None if there is none."""
    e_x = np.asarray(e_x, dtype=float)
    pos = np.flatnonzero(e_x > 0)
    if pos.size == 0:
        return None
    after = np.flatnonzero(e_x[pos[0]:] <= 0)
    if after.size == 0:
        return None
    k = pos[0] + after[0]
    e1, e0 = e_x[k], e_x[k - 1]
    return float(t[k] - (t[k] - t[k - 1]) * e1 / (e1 - e0))
