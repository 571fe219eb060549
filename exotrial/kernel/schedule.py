"""The I_c schedule's one rule: when a scheduled switch is due.

The compiled tick applies a trial's switches with :func:`switch_due`; the session finds the
I_c in force at a time (an operator's late catch, the events) with :func:`ic_at`, the same
rule. The tolerance keeps a switch at, say, 15.0 s on the tick whose time ``k·dt`` is
14.999999999999998 s in floating point.
"""

from __future__ import annotations

from ..jit.compiler import njit

SWITCH_TOLERANCE_S = 1e-9


@njit(inline=True)
def switch_due(t, t_start):
    """A switch starting at ``t_start`` (s) is in force at time ``t``."""
    return t >= t_start - SWITCH_TOLERANCE_S


def ic_at(profile: tuple[tuple[float, float], ...], t: float) -> float:
    """The value of a resolved piecewise-constant I_c profile ((t_start_s, I_c), ...) at
    time ``t``."""
    value = 0.0
    for k, (t_start, v) in enumerate(profile):  # the first segment holds from the start
        if k and not switch_due(float(t), float(t_start)):
            break
        value = v
    return value
