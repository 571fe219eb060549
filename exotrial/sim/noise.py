"""Seeded Gaussian noise for the 1 kHz simulation, drawn in blocks (numpy) and served as floats.

``random.gauss`` costs ~1 µs a call; serving pre-drawn floats from a list costs ~0.05 µs, which
matters at several draws per tick. Deterministic for a seed.
"""

from __future__ import annotations

import numpy as np

BLOCK = 4096


class Gauss:
    __slots__ = ("_rng", "_buf", "_i")

    def __init__(self, seed: int):
        self._rng = np.random.default_rng(seed)
        self._buf: list[float] = []
        self._i = 0

    def __call__(self, mu: float = 0.0, sigma: float = 1.0) -> float:
        """One draw of N(mu, sigma²) (same call shape as random.gauss)."""
        i = self._i
        if i >= len(self._buf):
            self._buf = self._rng.standard_normal(BLOCK).tolist()
            i = 0
        self._i = i + 1
        return mu + sigma * self._buf[i]
