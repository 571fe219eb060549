"""The simulated rig's trial in simulated time, compiled: its sensors, the control tick every
rig runs (:func:`exotrial.kernel.tick.control_tick`), the torque sent, the screen, the world.

:class:`~exotrial.device.fast_trial.FastTrial` builds the bundles over the objects' own arrays
and calls :func:`run`, so nothing is copied in or out.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from ..channels import Ch
from ..control.controller import ControlArrays
from ..jit.compiler import njit
from ..kernel.state import Check, Guard, Io, Saf, Trial, TrialArrays
from ..kernel.tick import control_tick
from ..taskmath import Task, TaskArrays
from . import rig
from .rig import Rig
from .subject import Subj


class World(NamedTuple):
    """The simulated world's arrays: the rig's, its mechanics', its subject's."""

    rig: np.ndarray  #: :class:`~.rig.Rig`
    mech: np.ndarray  #: :class:`~.plant.Mech`
    subject: np.ndarray  #: :class:`~.subject.Subj`
    vis: np.ndarray  #: the subject's visual delay line


class Noise(NamedTuple):
    """The pre-drawn Gaussian blocks and their next index (:meth:`~.noise.Gauss.block`)."""

    sensors: np.ndarray  #: the rig's sensors' draws
    sensors_i: np.ndarray
    subject: np.ndarray  #: the subject's motor noise
    subject_i: np.ndarray


class SimTrial(NamedTuple):
    """Everything a simulated tick advances: the control tick's bundles and the world."""

    trial: TrialArrays
    control: ControlArrays
    guard: Guard
    check: Check
    task: TaskArrays
    io: Io
    world: World
    noise: Noise


@njit(inline=True)
def sense(world, noise, io):
    """The simulated sensors' reading and ages, into ``io``."""
    rig.read(world.rig, world.mech, noise.sensors, noise.sensors_i, io.sensed)
    rig.ages(world.rig, io.ages)


@njit(inline=True)
def act(world, noise, tau, task, cursor_speed):
    """The torque sent, the cursors shown, the world advanced one period."""
    r = world.rig
    rig.write(r, tau)
    rig.show(r, task.state[Task.e_x], cursor_speed, task.state[Task.Omega_ref])
    rig.advance(r, world.mech, world.subject, world.vis, noise.subject, noise.subject_i)


@njit(inline=True)
def tick(sim, row):
    """A tick of the simulated rig in simulated time."""
    sense(sim.world, sim.noise, sim.io)
    tau = control_tick(sim.trial, sim.control, sim.guard, sim.check, sim.task, sim.io,
                       sim.trial.state[Trial.dt], row)
    act(sim.world, sim.noise, tau, sim.task, row[Ch.Omega_h])
    row[Ch.tau_drive] = sim.world.rig[Rig.tau_cmd]  # the simulated drive delivers what it is told
    row[Ch.tau_mus] = sim.world.rig[Rig.tau_mus]  # the truth the analysis is checked against
    row[Ch.a_flex] = sim.world.subject[Subj.a_flex]
    row[Ch.a_ext] = sim.world.subject[Subj.a_ext]


@njit(refcount=False)
def run(until, stop_every, sim, out):
    """Ticks until tick ``until`` (exclusive) or a trip; sample k goes to ``out[k]``. With
    ``stop_every`` > 0 it also stops at the first multiple of it after the subject reported
    difficulty (where the plain worker, looking every ``stop_every`` ticks, would see it)."""
    L, f, s = sim.trial.state, sim.guard.safety, sim.world.subject
    while L[Trial.k] < until:
        tick(sim, out[int(L[Trial.k])])
        if f[Saf.TRIP_CODE] != 0.0:
            break
        if stop_every > 0 and s[Subj.difficulty] != 0.0 and int(L[Trial.k]) % stop_every == 0:
            break
