"""A state layout declared once: its names give the compiled code's indices and the view's
attributes.

A layout is an :class:`enum.IntEnum` whose members count from 0 in the order written. numba
reads a member (``c[Ctl.I_c]``) as a constant, so the compiled functions index by name at no
cost; :func:`field` makes a member the readable view's float attribute of the same name.
No second list has to match the first by order.
"""

from __future__ import annotations

from enum import IntEnum
from typing import Any

import numpy as np


class Layout(IntEnum):
    """Base of a state layout: members are numbered 0, 1, 2 ... as written (``auto()``)."""

    @staticmethod
    def _generate_next_value_(name: str, start: int, count: int, last_values: list[Any]) -> int:
        return count


def array(layout: type[Layout], **values: float) -> np.ndarray:
    """A zeroed float64 state array of ``layout``, with the named members set."""
    a = np.zeros(len(layout))
    for name, v in values.items():
        a[layout[name]] = v
    return a


def field(i: Layout, doc: str = "") -> property:
    """A float attribute over element ``i`` of the view's ``_state`` array."""

    def get(self: Any) -> float:
        return float(self._state[i])

    def set_(self: Any, v: float) -> None:
        self._state[i] = v

    return property(get, set_, doc=doc or f"``{i.name}``, element {int(i)} of the state.")

