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
from enum import auto
from typing import NamedTuple

import numpy as np

from .jit.compiler import njit
from .jit.layout import Layout, array, field


def window_samples(window_s: float, dt: float) -> int:
    """Number of samples in the RMS window (at least one)."""
    return max(1, round(window_s / dt))


class Task(Layout):
    """The streaming task's state (the RMS window's squares are a buffer beside it)."""

    dt = auto()
    Omega_ref = auto()
    n = auto()  # samples in the RMS window
    i = auto()  # the buffer's next slot
    sumsq = auto()  # running sum of the buffer
    k = auto()  # samples taken
    t = auto()
    Omega_h = auto()
    x_ref = auto()
    x_h = auto()
    e_x = auto()
    t_c = auto()  # NaN until the subject catches up
    was_positive = auto()


class TaskArrays(NamedTuple):
    """The streaming task's arrays, the bundle :func:`task_step` takes."""

    state: np.ndarray  #: :class:`Task`
    window: np.ndarray  #: the RMS window's squared velocities


@njit(inline=True)
def task_step(task, omega):
    """Take the sample of angular velocity at the next time; return Omega_h (eqs. 8, 9)."""
    ts, buf = task.state, task.window
    w2 = omega * omega
    n = buf.shape[0]
    i = int(ts[Task.i])
    old = buf[i]
    buf[i] = w2
    i = (i + 1) % n
    ts[Task.i] = i
    ts[Task.sumsq] += w2 - old
    if i == 0:  # re-sum once per window: no drift of the running sum
        ts[Task.sumsq] = fsum(buf, n)
    prev_Omega, prev_e = ts[Task.Omega_h], ts[Task.e_x]
    Omega = math.sqrt(max(ts[Task.sumsq], 0.0) / n)
    ts[Task.Omega_h] = Omega
    k = int(ts[Task.k])
    if k > 0:
        ts[Task.x_h] += 0.5 * ts[Task.dt] * (prev_Omega + Omega)
    t = k * ts[Task.dt]
    ts[Task.t] = t
    ts[Task.k] = k + 1
    ts[Task.x_ref] = ts[Task.Omega_ref] * t
    e = ts[Task.x_ref] - ts[Task.x_h]
    ts[Task.e_x] = e
    if math.isnan(ts[Task.t_c]):
        if e > 0.0:
            ts[Task.was_positive] = 1.0
        elif ts[Task.was_positive] != 0.0:
            ts[Task.t_c] = t - ts[Task.dt] * e / (e - prev_e)  # e <= 0 < prev_e
    return Omega


class SprintTask:
    """Streaming sprint-task state, one :meth:`step` per sample: a named view over the arrays
    ``ts`` (:class:`Task`) and ``buf`` (the window's squared velocities) that
    :func:`task_step` advances, in the worker's loop or called from here."""

    __slots__ = ("_state", "buf", "arrays")

    def __init__(self, Omega_ref: float, window_s: float, dt: float):
        n = window_samples(window_s, dt)
        self._state = array(Task, dt=dt, Omega_ref=Omega_ref, n=n, t_c=math.nan)
        self.buf = np.zeros(n)
        self.arrays = TaskArrays(self._state, self.buf)  #: what the compiled step takes

    @property
    def ts(self) -> np.ndarray:
        """The state array (:class:`Task`) the compiled step advances in place."""
        return self._state

    dt = field(Task.dt, "Sample period, s.")
    Omega_ref = field(Task.Omega_ref, "The target's speed, rad/s.")
    sumsq = field(Task.sumsq, "Running sum of the window's squared velocities.")
    t = field(Task.t, "Time of the last sample, s.")
    Omega_h = field(Task.Omega_h, "RMS velocity over the window, rad/s.")
    x_ref = field(Task.x_ref, "Target cursor, rad.")
    x_h = field(Task.x_h, "Subject's cursor, rad.")
    e_x = field(Task.e_x, "Cursor error x_ref - x_h, rad (eq. 8).")

    @property
    def t_c(self) -> float | None:
        """Time to zero error, s (eq. 9); None until the subject catches up."""
        tc = float(self._state[Task.t_c])
        return None if math.isnan(tc) else tc

    def step(self, omega: float) -> float:
        """Take the sample of angular velocity at the next time; return Omega_h."""
        return task_step(self.arrays, float(omega))


@njit
def fsum(x, n):
    """``math.fsum`` of x[:n] (CPython's algorithm: Shewchuk's exact partials, then half-even
    rounding across them), which numba does not provide."""
    p = np.empty(128)  # partials: at most ~40 for doubles
    m = 0
    for k in range(n):
        v = x[k]
        i = 0
        for j in range(m):
            y = p[j]
            if abs(v) < abs(y):
                v, y = y, v
            hi = v + y
            lo = y - (hi - v)
            if lo != 0.0:
                p[i] = lo
                i += 1
            v = hi
        m = i
        if v != 0.0:
            p[m] = v
            m += 1
    hi, lo = 0.0, 0.0
    if m > 0:
        m -= 1
        hi = p[m]
        while m > 0:
            v = hi
            m -= 1
            y = p[m]
            hi = v + y
            lo = y - (hi - v)
            if lo != 0.0:
                break
        if m > 0 and ((lo < 0.0 and p[m - 1] < 0.0) or (lo > 0.0 and p[m - 1] > 0.0)):
            y = lo * 2.0
            v = hi + y
            if y == v - hi:
                hi = v
    return hi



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
    start = int(pos.min())  # the first positive sample
    after = np.flatnonzero(e_x[start:] <= 0)
    if after.size == 0:
        return None
    k = start + int(after.min())  # the first zero or negative one after it
    e1, e0 = e_x[k], e_x[k - 1]
    return float(t[k] - (t[k] - t[k - 1]) * e1 / (e1 - e0))
