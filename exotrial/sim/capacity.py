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

from .rig import SimRig
from .truth import PlantTruth

#: a comfortable speed is at most this share of the person's top RMS speed (ours; the
#: population's comfortable speeds sit at 0.28-0.45 of their top speeds but for the weakest,
#: who reached 0.81; at 0.62 the task's 1.2x target is 0.75 of the top speed)
TOP_SHARE = 0.58


@functools.lru_cache(maxsize=4096)
def top_speed(params, seconds: float = 6.0, dt: float = 1e-3) -> float:
    """The person's top RMS knee speed, rad/s, sprinting all out with the leg alone."""
    rig = SimRig(PlantTruth(), params, dt, 1)
    rig.start_trial(coupled=False, sprint=True)
    rig.subject.p = rig.subject.base  # its own vigour, not one trial's
    n, ms, counted = round(seconds / dt), 0.0, 0
    for k in range(n):
        rig.show(-100.0, 0.0, 100.0)  # far behind the target: all out throughout
        rig.advance()
        if k >= n // 2:
            omega = rig.read()[3]
            ms += omega * omega
            counted += 1
    return math.sqrt(ms / counted)
