"""The sampled channels: one row of a trial's data, with units.

A leaf module shared by the compiled tick, the worker's ring, the session's HDF5 files and the
GUI, so that a column's index is declared once: compiled code writes ``row[Ch.theta]``,
everything else reads ``CH["theta"]`` (the same number). The members' order is the files'
column order; readers go by the names stored with the data, and tests/test_architecture.py
pins the order so a file written today reads the same tomorrow.
"""

from __future__ import annotations

from enum import auto

from .jit.layout import Layout


class Ch(Layout):
    """A sample row's channels."""

    t = auto()
    theta = auto()
    omega = auto()
    acc = auto()
    tau_s = auto()
    tau_cmd = auto()
    tau_ic = auto()
    I_c = auto()
    Omega_h = auto()
    x_ref = auto()
    x_h = auto()
    e_x = auto()
    theta_ref = auto()
    safety = auto()
    period = auto()
    tau_drive = auto()
    #: simulation truth, NaN on a real rig: the simulated subject's muscle torque and its
    #: flexors' and extensors' activation (what the analysis's inverse dynamics and the
    #: simulated EMG are checked against)
    tau_mus = auto()
    a_flex = auto()
    a_ext = auto()


UNITS = {Ch.t: "s", Ch.theta: "rad", Ch.omega: "rad/s", Ch.acc: "rad/s^2", Ch.tau_s: "N m",
         Ch.tau_cmd: "N m", Ch.tau_ic: "N m", Ch.I_c: "kg m^2", Ch.Omega_h: "rad/s",
         Ch.x_ref: "rad", Ch.x_h: "rad", Ch.e_x: "rad", Ch.theta_ref: "rad", Ch.safety: "flags",
         Ch.period: "s", Ch.tau_drive: "N m", Ch.tau_mus: "N m", Ch.a_flex: "1", Ch.a_ext: "1"}

#: (name, unit) of every sampled channel, in row order.
CHANNELS: tuple[tuple[str, str], ...] = tuple((c.name, UNITS[c]) for c in Ch)
CH = {c.name: int(c) for c in Ch}
#: the simulation-truth channels' values on a rig with a person (nothing to know them from)
NO_MUSCLES = (float("nan"), float("nan"), float("nan"))
