"""The simulated population: each simulated subject is a person drawn from documented
distributions, not one person with noise (issue 15).

A person is drawn in three layers, each parameter with its source or reasoning:

* **Body size** — the paper's subjects: six healthy males, body mass 76.5 ± 14.1 kg, height
  178 ± 6 cm (mean ± s.d., §2.3). Mass and height are drawn jointly normal with correlation
  0.45 (ours: stature and mass correlate at r ≈ 0.4-0.5 in adult-male anthropometric
  surveys), truncated at ±2.5 s.d.
* **Shank and foot** about the knee, from Winter's segment table (Winter, *Biomechanics and
  Motor Control of Human Movement*, 4th ed., 2009, Table 4.1, "foot and leg"): mass 0.061 M,
  segment length (femoral condyles to medial malleolus) 0.246 H, centre of mass 0.606 of it
  below the knee, radius of gyration about the knee 0.735 of it. So
  ``I_h = 0.061 M (0.735 · 0.246 H)²`` (0.48 kg·m² for the paper's mean subject; the paper's
  literature values 0.414-0.437, its own estimate ~0.3, note 3) and the gravity stiffness
  ``k_grav = 0.061 M g · 0.606 · 0.246 H``. People depart from a table's mean proportions:
  each is scaled by its own factor, log-normal with a 10 % coefficient of variation (ours:
  regression-based segment inertias differ from imaging measurements of the same people by
  about that much).
* **The person's control** (ours; the paper measures none of it, so each is a spread around
  the value the single simulated subject had, wide enough to be people and no wider):

  - strength for swinging ``a_max``: 3 N·m at the mean body size, scaled by ``(M/76.5)^(2/3)``
    (muscle cross-section with body size under geometric similarity) and by a personal factor,
    log-normal with a 25 % coefficient of variation (healthy young men's knee strength at the
    same body size varies by 20-30 %); braking ``a_brake`` shares the personal factor;
  - comfortable swing speed ``Omega_comfort``, 1.6-2.4 rad/s RMS (it sets the task's target,
    ``Omega_ref`` = 1.2 × the preferred velocity, so it is measured, not assumed);
  - visual delay 0.12-0.20 s (visuomotor reaction to a moving cursor);
  - ``K_e``, how hard the person closes the gap to the target, 0.6-1.4 1/s (a strategy);
  - how fast its internal model learns, ``learn_s`` 2-5 s of swinging (ours; tens of swings,
    Shadmehr & Mussa-Ivaldi 1994). **Calibrated against the paper**: with 3-8 s the model
    stayed wrong through much of catch trial #11 and #11 / #10 came out 0.889-0.933 on seeds
    101-601 (under 0.90 on 2 of 6 sets; the paper 0.96); 2-5 s gave 0.91-0.95;
  - when the sprint gives way to tracking, the cursors' time to contact ``tau_c`` 0.4-0.9 s
    (ours: about the time a ~1 Hz swing needs to shed its surplus speed in one or two
    strokes);
  - how much a lead over the target is corrected, ``lead_share`` 0.15-0.45 of a lag's gain.
    **Calibrated against the paper**: the paper's subjects overshot in ASSIST and stayed
    ahead (Figure 11(c), α_E < 0) and the lead shrank when I_c was taken away (§2.3.5, #4 and
    #8 < 1). On seeds 101-601 a share of 1 (a lead corrected like a lag) left them nearly
    level with the target after the overshoot: #4, #8 at or above 1 on 2-4 of 6 sets; 0.3
    for all put them under 1 on 5-6 of 6. So these targets test this choice only on
    held-out seeds;
  - willingness to use the exoskeleton's energy rather than co-contract: the share of the
    damping lost to the exoskeleton that co-contraction restores, ``cc_share`` 0.5-1.1, and the
    strength of full co-contraction, ``K_cc`` 6-15 N·m/rad with ``B_cc`` 0.8-2.0 N·m·s/rad
    (scaled together by 1.0-2.5; knee stiffness under voluntary co-contraction reaches tens of
    N·m/rad, so even the strongest is moderate). **Calibrated against the paper**: the paper
    measures no co-contraction; ``cc_share`` sets how much slower ASSIST stays than UNCOUPLED
    (the paper's +19.0 %). On seeds 301-306 (a bench of single trials) a share of 1.0 for all
    gave +15 %, 1.5 gave +45 %, 0.6 gave +3 %; the range was then chosen on seeds 501-506 and
    601-606. So t_c ASSIST vs UNCOUPLED tests this choice only on held-out seeds;
  - how the calibration report is made: the braking share felt as "hard to reverse",
    ``brake_threshold`` 0.52-0.62. **Calibrated against the paper**: the paper gives only the
    result, reports at -0.12 to -0.15 kg·m² (-0.1417 ± 0.0133); with 0.55-0.75 the reports
    fell at -0.12 to -0.20, each 0.01 of threshold moving them by about -0.0035 kg·m². So the
    calibrated-I_c targets test this choice only on held-out seeds, not independently;
  - passive knee damping ``b_h`` 0.20-0.32 N·m·s/rad and stiffness ``k_h`` 0.3-0.8 N·m/rad
    (ours, the single simulated subject's ranges: small beside gravity's ~12 N·m/rad);
  - where the person stops pushing outward, ``A_comfort`` 0.7-0.9 rad.

* **One sprint to the next** (ours): people do not repeat a sprint the same way twice. Each
  sprint trial draws the person's vigour (``a_max`` and ``a_brake`` together, coefficient of
  variation 16 %), its gap gain ``K_e`` (30 %) and ``tau_c`` (50 %) afresh around its own
  values (:func:`sprint`; the body and everything learnt stay). The paper gives no
  trial-level spread, but its p-values imply one: condition p = 0.007 and trial number
  p = 0.508 for t_c with 6 subjects, against 7e-28 for a population without this variation.
  With it t_c varies by 14-18 % (mean coefficient of variation within a person and
  condition) and the condition's p is 8e-9 to 0.25 across ten seed sets (trial: 0.11-0.98).
  **Calibrated against the paper**: with 12 % / 25 % / 50 % the between-subject s.d. of t_c
  U→B was 10-25 pp (under 15 on 2 of 6 sets); with 20 % vigour #11 / #10 fell under 0.90 on
  3 of 6 (one trial each: its spread grows with the vigour's). 16 % / 30 % / 50 % was chosen
  on seeds 101-601, so the s.d. target tests it only on held-out seeds. Free swing
  (preferred speed, calibration) is the person as drawn.

The figures in these calibration notes were measured before the drive's lead
(:data:`.subject.DRIVE_LEAD`) was added to the subject; the lead was chosen after them, with
every range here fixed (its note gives the figures with and without it).

The subject still never reads the condition or ``I_c``.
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
CC_SHARE = (0.5, 1.1)  # share of the damping lost to the exoskeleton that co-contraction restores
LEARN_S = (2.0, 5.0)  # time constant of the internal model's learning, s of swinging
TAU_C = (0.4, 0.9)  # time to contact at which the sprint gives way to tracking, s
LEAD_SHARE = (0.15, 0.45)  # how much a lead over the target is corrected, share of a lag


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
           "learn_s")


def _widen(r: random.Random, lo: float, hi: float, spread: float) -> float:
    """``r.uniform(lo, hi)`` with its deviation from the middle scaled by ``spread`` (the
    same draw from the stream whatever the spread), kept above a tenth of the middle."""
    x = r.uniform(lo, hi)
    if spread == 1.0:  # the calibrated population, bit for bit
        return x
    mid = 0.5 * (lo + hi)
    return max(0.1 * mid, mid + spread * (x - mid))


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
    return within_capacity(person)


def within_capacity(person: SubjectParams) -> SubjectParams:
    """The comfortable speed a person's own strength allows: at most ``TOP_SHARE`` of its top
    speed (sim/capacity.py). Strength and comfortable speed are drawn apart; a weak person
    who drew a brisk comfortable speed would otherwise swing comfortably near its limit and
    could never sprint to the task's 1.2x of it (issue 31: sim2204)."""
    most = TOP_SHARE * top_speed(person)
    if person.Omega_comfort <= most:
        return person
    return replace(person, Omega_comfort=most)
