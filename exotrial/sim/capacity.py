"""How fast a simulated person can swing the leg at all: its top RMS speed, all out.

A person's comfortable speed is a share of what it can do: nobody swings comfortably at a
speed it can barely exceed (the self-selected speed of a movement is well below its maximum,
as walking's is: comfortable gait speed is about 70 % of the fastest in adults, Bohannon,
Age Ageing 1997). The population (sim/population.py) draws strength and comfortable speed
each with its own spread; where the two together would make a person whose comfortable
speed is within ``TOP_SHARE`` of its top speed, the comfortable speed is what its capacity
allows. The top speed is measured here as the paper would: the leg alone (the exoskeleton
uncoupled), the person sprinting all out at its own vigour for ``seconds``, the RMS velocity
over the second half.
"""

from __future__ import annotations

import functools
import math
from dataclasses import replace

import numpy as np

from ..jit.compiler import njit
from ..kernel.state import Sensed
from . import rig
from .loop import Noise, World
from .rig import SimRig
from .truth import PlantTruth

#: a comfortable speed is at most this share of the person's top RMS speed (ours; the
#: population's comfortable speeds sit at 0.28-0.45 of their top speeds but for the weakest,
#: who reached 0.81; at 0.62 the task's 1.2x target is 0.75 of the top speed)
TOP_SHARE = 0.58


@functools.lru_cache(maxsize=4096)
def top_speed(params, seconds: float = 6.0, dt: float = 1e-3) -> float:
    """The person's top RMS knee speed, rad/s, sprinting all out with the leg alone (its own
    leg: no load to respond to and no device to leave work to)."""
    sim = SimRig(PlantTruth(), replace(params, load_gain=0.0, slack=0.0), dt, 1)
    sim.start_trial(coupled=False, sprint=True)
    sim.subject.p = sim.subject.base  # its own vigour, not one trial's
    n = round(seconds / dt)
    g_buf, g_i = sim.rng.block(rig.DRAWS_PER_TICK * n + 3)
    gs_buf, gs_i = sim.subject.rng.block(n // rig.SUBJECT_EVERY + 2)
    subject = sim.subject
    world = World(rig=sim.r, mech=sim.mech.m, subject=subject.s, vis=subject.vis)
    noise = Noise(sensors=g_buf, sensors_i=g_i, subject=gs_buf, subject_i=gs_i)
    return _all_out(world, noise, np.zeros(len(Sensed)), n)


@njit(refcount=False)
def _all_out(world, noise, sensed, n):
    """``n`` ticks of the leg alone far behind the target (all out throughout); the RMS of
    the gyroscope's angular velocity over the second half."""
    r = world.rig
    ms, counted = 0.0, 0
    for k in range(n):
        rig.show(r, -100.0, 0.0, 100.0)
        rig.advance(r, world.mech, world.subject, world.vis, noise.subject, noise.subject_i)
        if k >= n // 2:
            rig.read(r, world.mech, noise.sensors, noise.sensors_i, sensed)
            ms += sensed[Sensed.gyro] * sensed[Sensed.gyro]
            counted += 1
    return math.sqrt(ms / counted)
