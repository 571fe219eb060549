"""A simulated person's parameters: the data the population draws and the subject model reads.

Its own module so that :mod:`.population` (which draws it) and :mod:`.subject` (which runs it)
both import it and not each other, with the draws both use: the population's factors, and
how one sprint differs from the next (:func:`sprint`, read by the subject at each sprint
trial). What each parameter means, and where its value comes from, is written in
:mod:`.subject` and :mod:`.population`.
"""

from __future__ import annotations

import math
import random
from dataclasses import dataclass, replace

from ..control.params import LegParams


@dataclass(frozen=True)
class SubjectParams:
    leg: LegParams
    a_max: float = 5.0  # largest swing effort, N·m
    a_brake: float = 3.0  # largest braking effort, N·m
    v_max: float = 14.0  # unloaded knee velocity, rad/s (force-velocity)
    w: float = 0.3  # velocity scale of the rhythm generator, rad/s
    Omega_comfort: float = 2.0  # preferred RMS velocity in free swing, rad/s
    K_e: float = 1.0  # gap closing gain, 1/s: desired speed = Omega_ref + K_e e_x
    K_p: float = 3.0  # effort per speed error, N·m per rad/s
    K_i: float = 0.3  # integral effort gain, N·m per rad
    visual_delay_s: float = 0.15
    noise: float = 0.05  # relative motor noise
    brake_threshold: float = 0.65  # braking share of muscle power that feels "hard to reverse"
    A_comfort: float = 0.8  # beyond this angle (rad) the subject stops pushing outward
    prop_tau_s: float = 0.5  # proprioceptive averaging of the felt RMS velocity, s
    K_cc: float = 6.0  # knee stiffness added by full co-contraction, N·m/rad
    B_cc: float = 0.8  # knee damping added by full co-contraction, N·m·s/rad
    cc_share: float = 1.0  # share of the damping lost to the exoskeleton co-contraction restores
    cc_s: float = 0.5  # time constant of co-contraction following its target, s
    learn_s: float = 5.0  # time constant of the internal model's learning, s of swinging
    tau_c: float = 0.6  # time to contact of the cursors at which the sprint gives way, s
    lead_share: float = 1.0  # how much a lead over the target is corrected, share of a lag
    #: how its push follows the inertia it feels (subject.felt_load): 1 in proportion, 0 not
    load_gain: float = 0.0
    #: how much of the work it feels the device do it leaves to it (subject.felt_load): 0-1
    slack: float = 0.0
    mass_kg: float = 76.5  # the person's body mass and height (the leg was built from them)
    height_m: float = 1.78


#: one sprint to the next (coefficients of variation): vigour, gap gain, when the sprint ends
TRIAL_VIGOUR_CV, TRIAL_GAP_CV, TRIAL_TAU_C_CV = 0.16, 0.30, 0.50


def truncated_normal(r: random.Random, limit: float = 2.5) -> float:
    """A standard normal draw cut at ``limit`` (no person is drawn beyond 2.5 s.d.)."""
    while True:
        z = r.gauss(0.0, 1.0)
        if abs(z) <= limit:
            return z


def lognormal(r: random.Random, cv: float) -> float:
    """A factor of mean 1 and the given coefficient of variation."""
    s = math.sqrt(math.log(1.0 + cv * cv))
    return math.exp(s * truncated_normal(r) - 0.5 * s * s)


def sprint(person: SubjectParams, r: random.Random) -> SubjectParams:
    """The person as it runs one sprint trial: its vigour (``a_max``, ``a_brake``), how hard
    it closes the gap (``K_e``) and when it eases off (``tau_c``) vary from one trial to the
    next around its own (:mod:`.population`'s docstring gives the spread's reasoning)."""
    vigour = lognormal(r, TRIAL_VIGOUR_CV)
    return replace(person, a_max=person.a_max * vigour, a_brake=person.a_brake * vigour,
                   K_e=person.K_e * lognormal(r, TRIAL_GAP_CV),
                   tau_c=person.tau_c * lognormal(r, TRIAL_TAU_C_CV))
