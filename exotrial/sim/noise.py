"""Seeded Gaussian noise for the 1 kHz simulation, drawn in blocks (numpy) and served as floats.

``random.gauss`` costs ~1 µs a call; serving pre-drawn floats from a list costs ~0.05 µs, which
matters at several draws per tick. Deterministic for a seed. Compiled code draws from the same
blocks (:meth:`Gauss.block`, :func:`gauss`), so a trial gets the same noise whichever loop
runs it.
"""

from __future__ import annotations

from enum import auto

import numpy as np

from ..jit.compiler import njit
from ..jit.layout import Layout

BLOCK = 4096


class Draw(Layout):
    """The block's index array (:meth:`Gauss.block`): one element."""

    next = auto()  # the next undrawn value


@njit(inline=True)
def gauss(buf, gi, mu, sigma):
    """One draw of N(mu, sigma²) from a pre-drawn block (:meth:`Gauss.block`; the caller
    makes sure it is long enough); ``gi`` is the index array (:class:`Draw`)."""
    i = gi[Draw.next]
    gi[Draw.next] = i + 1
    return mu + sigma * buf[i]


class Gauss:
    __slots__ = ("_rng", "_buf", "_arr", "_i")

    def __init__(self, seed: int):
        self._rng = np.random.default_rng(seed)
        self._arr = np.empty(0)
        self._buf: list[float] | None = []
        self._i = 0

    def __call__(self, mu: float = 0.0, sigma: float = 1.0) -> float:
        """One draw of N(mu, sigma²) (same call shape as random.gauss)."""
        i = self._i
        if i >= len(self._arr):
            self._set(self._rng.standard_normal(BLOCK))
            i = 0
        if self._buf is None:  # served as floats: a list of the block, made once it is used
            self._buf = self._arr.tolist()
        self._i = i + 1
        return mu + sigma * self._buf[i]

    def block(self, n: int) -> tuple[np.ndarray, np.ndarray]:
        """The undrawn values, at least ``n`` of them (more blocks drawn as needed), and the
        index of the next one as a one-element array; give it back with :meth:`consumed`."""
        rest = len(self._arr) - self._i
        if rest < n:
            more = [self._rng.standard_normal(BLOCK) for _ in range(-(-(n - rest) // BLOCK))]
            self._set(np.concatenate([self._arr[self._i:], *more]))
            self._i = 0
        return self._arr, np.array([self._i], dtype=np.int64)

    def consumed(self, index: np.ndarray) -> None:
        """The compiled loop drew up to ``index`` (from :meth:`block`)."""
        self._i = int(index[Draw.next])

    def _set(self, arr: np.ndarray) -> None:
        """A new block; its list for :meth:`__call__` is made when a draw first needs it (the
        compiled loop reads the array, and a trial's block is ~10^4 values)."""
        self._arr, self._buf = arr, None
