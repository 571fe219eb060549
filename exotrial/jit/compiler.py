"""numba's ``njit`` with the on-disk cache in a folder keyed by the kernels' source."""

from __future__ import annotations

import numba

from .cache import cache_dir


def njit(fn=None, *, inline: bool = False, refcount: bool | None = None):
    """``numba.njit(cache=True)`` caching in :func:`cache_dir` (numba picks the folder when a
    function is decorated; other packages' caches are left where they are).

    No ``fastmath``: IEEE arithmetic, the same results as the plain classes. ``error_model``
    numpy: a division by zero gives inf or NaN (which the safety trips on) instead of a
    check before every division. ``inline``: the function's body is inlined where it is
    called (the per-tick functions: a call passing a dozen arrays costs more in reference
    counting than the tick's arithmetic).

    ``refcount``: numba's reference counting of arrays (its NRT), by default off for the
    inlined per-tick functions and on otherwise. The tick's state travels in named bundles
    (namedtuples of arrays, :mod:`exotrial.kernel.state`), and with counting on every read of
    a bundle's field is an atomic increment and decrement: ~30 ns a read, which made the
    compiled trial twice as slow (bench/controller.py). The per-tick functions never make or
    return an array, and their caller holds every array for the call, so nothing needs
    counting; one that allocated would fail to compile, not run unsafely."""
    if fn is None:
        return lambda f: njit(f, inline=inline, refcount=refcount)
    nrt = (not inline) if refcount is None else refcount
    config = numba.config  # its settings are set at import time, unseen by type checkers
    prev = config.CACHE_DIR  # type: ignore[attr-defined]
    config.CACHE_DIR = str(cache_dir())  # type: ignore[attr-defined]
    try:
        return numba.njit(cache=True, error_model="numpy", _nrt=nrt,  # type: ignore[call-overload]
                          inline="always" if inline else "never")(fn)
    finally:
        config.CACHE_DIR = prev  # type: ignore[attr-defined]
