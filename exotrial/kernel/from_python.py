"""The real rig's tick called from Python, every tick: its bundles passed as one plain tuple.

numba types a plain tuple of arrays in C (~0.04 µs an array) but a NamedTuple in Python (a
bundle of 15 arrays ~2.6 µs a call: bench/controller.py's Python tick went from 6.9 to 9.5
µs), so :func:`flatten` lays the bundles' arrays out in one tuple, once per trial, and the
compiled :func:`tick_from_python` rebuilds the bundles from it by name: each array's place is
found from the bundles' own field names (``AT["trial.state"]``), the same on both sides.
"""

from __future__ import annotations

from ..control.controller import ControlArrays
from ..jit.compiler import njit
from ..taskmath import TaskArrays
from .state import Check, Guard, Io, TrialArrays
from .tick import control_tick

#: the bundles control_tick takes, in the order of its arguments
BUNDLES = (("trial", TrialArrays), ("control", ControlArrays), ("guard", Guard),
           ("check", Check), ("task", TaskArrays), ("io", Io))
#: each array's place in the flat tuple, by "bundle.field"
AT = {name: k for k, name in enumerate(
    f"{b}.{f}" for b, cls in BUNDLES for f in cls._fields)}


def flatten(trial: TrialArrays, control: ControlArrays, guard: Guard, check: Check,
            task: TaskArrays, io: Io) -> tuple:
    """The bundles' arrays in one plain tuple, each at its place in :data:`AT`."""
    given = {"trial": trial, "control": control, "guard": guard, "check": check,
             "task": task, "io": io}
    flat: list = [None] * len(AT)
    for b, cls in BUNDLES:
        for f in cls._fields:
            flat[AT[f"{b}.{f}"]] = getattr(given[b], f)
    return tuple(flat)


# each place as a plain int, frozen into the compiled code
_T_STATE, _T_SWITCHES = AT["trial.state"], AT["trial.switches"]
_T_SWITCHED_AT, _T_EXCITATION = AT["trial.switched_at"], AT["trial.excitation"]
_C_CTL, _C_ADM, _C_LOWPASS = AT["control.ctl"], AT["control.adm"], AT["control.lowpass"]
_G_SAFETY, _G_ENERGY = AT["guard.safety"], AT["guard.energy"]
_K_STATE, _K_LOWPASSES = AT["check.state"], AT["check.lowpasses"]
_A_STATE, _A_WINDOW = AT["task.state"], AT["task.window"]
_I_SENSED, _I_AGES = AT["io.sensed"], AT["io.ages"]


@njit(refcount=False)
def tick_from_python(flat, dt, row):
    """:func:`~.tick.control_tick` called from Python: its bundles rebuilt from ``flat``
    (:func:`flatten`)."""
    return control_tick(
        TrialArrays(flat[_T_STATE], flat[_T_SWITCHES], flat[_T_SWITCHED_AT],
                    flat[_T_EXCITATION]),
        ControlArrays(flat[_C_CTL], flat[_C_ADM], flat[_C_LOWPASS]),
        Guard(flat[_G_SAFETY], flat[_G_ENERGY]), Check(flat[_K_STATE], flat[_K_LOWPASSES]),
        TaskArrays(flat[_A_STATE], flat[_A_WINDOW]), Io(flat[_I_SENSED], flat[_I_AGES]),
        dt, row)
