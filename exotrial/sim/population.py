"""The simulated population: each simulated subject is a person drawn from documented
distributions (body size from the paper's subjects, segments from Winter's table, the person's
control from ranges with their reasons), not one person with noise (issue 15).

Every distribution, its source, and which seed sets calibrated which range:
docs/simulation.md, "The population".
"""

from __future__ import annotations

import math
import random
from dataclasses import replace

from ..control.params import LegParams
from .capacity import TOP_SHARE, top_speed
from .person import SubjectParams, lognormal, truncated_normal

G = 9.81
#: the paper's subjects (§2.3): body mass and height, mean and s.d.
MASS_KG, MASS_SD = 76.5, 14.1
HEIGHT_M, HEIGHT_SD = 1.78, 0.06
MASS_HEIGHT_R = 0.45
#: Winter 2009, Table 4.1, foot and leg
LEG_MASS_SHARE, LEG_LENGTH_SHARE, LEG_COM, LEG_GYRATION_KNEE = 0.061, 0.246, 0.606, 0.735
SEGMENT_CV = 0.10
STRENGTH_CV = 0.25
COCONTRACTION_SCALE = (1.0, 2.5)  # × (K_cc 6 N·m/rad, B_cc 0.8 N·m·s/rad)
BRAKE_THRESHOLD = (0.52, 0.62)  # braking share felt as "hard to reverse" (calibration report)
CC_SHARE = (0.4, 1.6)  # share of the damping lost to the exoskeleton that co-contraction restores
LEARN_S = (2.0, 5.0)  # time constant of the internal model's learning, s of swinging
TAU_C = (0.4, 0.9)  # time to contact at which the sprint gives way to tracking, s
LEAD_SHARE = (0.15, 0.45)  # how much a lead over the target is corrected, share of a lag
LOAD_GAIN = (-1.4, 1.0)  # how the push follows the felt inertia (subject.felt_load)
SLACK = (0.0, 0.25)  # how much of the work it feels the device do it leaves to it
#: a person holds back under a load (a negative load_gain) in full only with this much top
#: speed to spare, in comfortable speeds beyond the least within_capacity allows; less, in
#: proportion (a weak, brisk person cannot afford to: seed 300101 missed 4 of 21 sprints)
SPARE_FULL = 1.0


def body(r: random.Random) -> tuple[float, float]:
    """Body mass (kg) and height (m), jointly normal as the paper's subjects."""
    z1, z2 = truncated_normal(r), truncated_normal(r)
    z_h = MASS_HEIGHT_R * z1 + math.sqrt(1.0 - MASS_HEIGHT_R**2) * z2
    return MASS_KG + MASS_SD * z1, HEIGHT_M + HEIGHT_SD * z_h


def leg(r: random.Random, mass: float, height: float) -> LegParams:
    """Shank and foot about the knee from Winter's table, scaled by the person's own build."""
    m, length = LEG_MASS_SHARE * mass, LEG_LENGTH_SHARE * height
    own = lognormal(r, SEGMENT_CV)
    return LegParams(I_h=own * m * (LEG_GYRATION_KNEE * length) ** 2,
                     k_grav=own * m * G * LEG_COM * length,
                     b_h=r.uniform(0.2, 0.32), k_h=r.uniform(0.3, 0.8))


#: the personal factors ``spread`` widens (:func:`draw`): the person's control, which the
#: paper measures none of (the model's choices above); the body (the paper's measured mass
#: and height, Winter's proportions) and the perception (visual delay) are left as drawn
WIDENED = ("a_max", "a_brake", "cc_share", "K_cc", "B_cc", "K_e", "tau_c", "lead_share",
           "learn_s", "load_gain", "slack")


def _widen(r: random.Random, lo: float, hi: float, spread: float,
           floor: float | None = 0.1) -> float:
    """``r.uniform(lo, hi)`` with its deviation from the middle scaled by ``spread`` (the
    same draw from the stream whatever the spread), kept above ``floor`` of the middle (None:
    a factor that may be negative, no floor)."""
    x = r.uniform(lo, hi)
    if spread == 1.0:  # the calibrated population, bit for bit
        return x
    mid = 0.5 * (lo + hi)
    wide = mid + spread * (x - mid)
    return wide if floor is None else max(floor * mid, wide)


def draw(seed: int, spread: float = 1.0) -> SubjectParams:
    """One simulated person (``SubjectParams``) from a seed; see the module docstring.

    ``spread`` widens the population's personal factors (:data:`WIDENED`) around their
    centres: a log-normal factor's coefficient of variation and a uniform range's half-width
    are multiplied by it. 1 is the population calibrated against the paper; a planner
    (exotrial-design --spread-scale) asks how its answer moves if people vary more."""
    r = random.Random(seed)
    mass, height = body(r)
    strength = (mass / MASS_KG) ** (2.0 / 3.0) * lognormal(r, STRENGTH_CV * spread)
    cc = _widen(r, *COCONTRACTION_SCALE, spread)
    person = SubjectParams(
        leg=leg(r, mass, height),
        a_max=3.0 * strength, a_brake=3.0 * strength * lognormal(r, 0.10 * spread),
        Omega_comfort=r.uniform(1.6, 2.4), K_e=_widen(r, 0.6, 1.4, spread),
        visual_delay_s=r.uniform(0.12, 0.20),
        brake_threshold=r.uniform(*BRAKE_THRESHOLD),
        A_comfort=r.uniform(0.7, 0.9),
        K_cc=6.0 * cc, B_cc=0.8 * cc, cc_share=_widen(r, *CC_SHARE, spread),
        learn_s=_widen(r, *LEARN_S, spread),
        mass_kg=mass, height_m=height,
        tau_c=_widen(r, *TAU_C, spread), lead_share=_widen(r, *LEAD_SHARE, spread))
    if person.cc_share > 1.0 and strength < 1.0:  # co-contracting beyond the loss: the strong
        person = replace(person, cc_share=max(1.0, person.cc_share * strength))
    person = within_capacity(person)
    # drawn last: every factor above is the draw it was before these were added (issue 41)
    gain = _widen(r, *LOAD_GAIN, spread, floor=None)
    slack = _widen(r, *SLACK, spread)
    # holding back under a load, and slacking, are for those with speed to spare
    spare = top_speed(person) / person.Omega_comfort - 1.0 / TOP_SHARE
    afford = min(1.0, max(0.0, spare / SPARE_FULL))
    return replace(person, load_gain=gain * afford if gain < 0.0 else gain,
                   slack=min(1.0, slack) * afford)


def within_capacity(person: SubjectParams) -> SubjectParams:
    """The comfortable speed a person's own strength allows: at most ``TOP_SHARE`` of its top
    speed (sim/capacity.py). Strength and comfortable speed are drawn apart; a weak person
    who drew a brisk comfortable speed would otherwise swing comfortably near its limit and
    could never sprint to the task's 1.2x of it (issue 31: sim2204)."""
    most = TOP_SHARE * top_speed(person)
    if person.Omega_comfort <= most:
        return person
    return replace(person, Omega_comfort=most)
