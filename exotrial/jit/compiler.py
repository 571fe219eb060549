"""numba's ``njit`` with the on-disk cache in a folder keyed by the kernels' source."""

from __future__ import annotations

import numba

from .cache import cache_dir


def njit(fn=None, *, inline: bool = False):
    """``numba.njit(cache=True)`` caching in :func:`cache_dir` (numba picks the folder when a
    function is decorated; other packages' caches are left where they are).

    No ``fastmath``: IEEE arithmetic, the same results as the plain classes. ``error_model``
    numpy: a division by zero gives inf or NaN (which the safety trips on) instead of a
    check before every division. ``inline``: the function's body is inlined where it is
    called (the per-tick functions: a call passing a dozen arrays costs more in reference
    counting than the tick's arithmetic)."""
    if fn is None:
        return lambda f: njit(f, inline=inline)
    config = numba.config  # its settings are set at import time, unseen by type checkers
    prev = config.CACHE_DIR  # type: ignore[attr-defined]
    config.CACHE_DIR = str(cache_dir())  # type: ignore[attr-defined]
    try:
        return numba.njit(cache=True, error_model="numpy",
                          inline="always" if inline else "never")(fn)
    finally:
        config.CACHE_DIR = prev  # type: ignore[attr-defined]
