"""A simulated subject: a leg pendulum driven by a small sensorimotor model.

What it senses, like a person: its own leg (angle, velocity, the muscle torque it produces,
the strap force of the brace on the shank) and, in sprint trials, the two cursors on the
screen (seen with a visual delay). It never reads the condition, I_c or any exoskeleton
parameter: every difference between conditions comes out of the physics in ``plant.py``.

Model (ours; the paper has none):

* Rhythm generator: muscle torque in phase with the leg's velocity, led by a phase that grows
  with effort: ``τ = a · s(θ, ψ)``, ``s = tanh(ψ/w) + (1-|tanh(ψ/w)|)·(-sign θ)``,
  ``ψ = θ̇ − φ·ω̂_n·θ``. Velocity feedback is the simplest oscillator that locks to the leg's
  own natural frequency (so more inertia means slower swings, §3.1); the second term pushes
  toward the centre at each reversal and starts the swing from rest. The lead
  ``φ = DRIVE_LEAD · a⁺/a_max`` (``ω̂_n`` the natural frequency its internal model believes,
  ``√((k_grav + k_h)/I_hat)``) turns the drive before the leg reverses: in fast cyclic
  movement activation leads the motion, the antagonist braking the limb before it reverses
  (the triphasic pattern, Hallett, Shahani & Young, J. Neurol. Neurosurg. Psychiatry 1975).
  It acts as an active stiffness, so a sprint swings faster, as the paper's subjects did in
  the catch-up (Figure 9(b)). Without it, the wide swing of the catch-up ran at 0.89 of the
  pendulum's natural frequency (slower than free swing). With it, 1.00 (0.94-1.13 for 5-95 %
  of the UNCOUPLED trials of 48 subjects, seeds 2301-3001). Free swing, at little effort,
  barely changes (under 1 %).
  ``DRIVE_LEAD`` = 0.5 rad (29°) at full effort is ours. **Calibrated against the paper**:
  on seeds 101-601 and 701-1401, 0 (no lead), 0.5 and 0.8 met 170, 175 and 175 of 182
  targets. With 0.5, t_c BASELINE vs UNCOUPLED came closer to the paper's +41.7 % (mean +39
  against +34 over 22 seed sets), and so did its between-subject s.d. (27 against 22 pp).
* Effort ``a`` (N·m) regulates swing vigour. Vision sets the goal, proprioception regulates
  the leg: the subject compares a wanted leg speed with the RMS velocity it feels in its own
  leg (0.5 s averaging). In free swing it wants its comfortable speed. A sprint trial has two
  phases, as the paper's instruction does (catch up, then track, §2.3.1):

  - **the catch-up is all out**: effort ``a_max`` until the cursors' time to contact, the gap
    seen over the speed by which its cursor is closing on the target's, falls under
    ``tau_c`` (0.4-0.9 s). Timing an approach by the time to contact of the gap is Lee's tau
    (Lee, Perception 1976; Lee, Ecol. Psychol. 1998);
  - **then tracking**: it wants ``Omega_ref + K_e·gap`` (the cursors read after the visual
    delay), a PI law saturated at ``a_max`` pushing and ``-a_brake`` braking. Its integral is a
    drive level that holds the swing: never negative, and started at what the internal
    model (below) says holds the target's speed, ``(π/2√2)·b_hat·Omega_ref`` (the power the
    felt damping takes from a push of mean |θ̇|; Wolpert & Kawato's feed-forward internal
    model). Where the model has learnt negative damping (ASSIST) that is nothing: the
    exoskeleton's energy swings the leg and only braking is left. A lead over the target is
    corrected only by ``lead_share`` of what a lag of the same size is (the gap is
    ``e_x`` behind, ``lead_share·e_x`` ahead): the instruction was to catch up, and once
    ahead the task feels done. With both, the subject overshoots in ASSIST and stays ahead,
    as the paper's did (Figure 11(c), the right-plane zero α_E of §3.2.4; and the lead
    shrinking when the catch trials take I_c away, §2.3.5), while in UNCOUPLED and BASELINE,
    where the swing needs a push, the drive holds it level (α_E ≈ 0).

  A force-velocity factor, activation dynamics (40 ms) and signal-dependent motor noise act on
  the effort. Vigour, gap gain and ``tau_c`` vary from one sprint to the next
  (:func:`.person.sprint`).
* Amplitude: past a comfortable angle the subject stops pushing outward (people keep the foot
  clear of the chair and the knee short of full extension), so vigour must come partly from
  frequency, as in the paper (Figure 9).
* An internal model of the leg it moves (adaptation within the session, issue 15): the felt
  inertia ``I_hat`` and damping ``b_hat`` of leg and exoskeleton together, learnt from the
  motion. Each step the subject compares its own torque with what its model says the motion
  needed (``I_hat θ̈ + b_hat θ̇`` plus its own leg's gravity and stiffness, which it knows)
  and corrects both by the residual correlated with θ̈ and θ̇, normalised so that the time
  constant is ``learn_s`` seconds of swinging (least-mean-squares identification; people
  adapt to a changed limb load within tens of movements, Shadmehr & Mussa-Ivaldi 1994). It
  starts at the subject's own leg and is carried from trial to trial, never reset: it never
  reads the condition or I_c, it learns them. Alone it finds its own leg; coupled, the
  exoskeleton's 0.22 kg·m² (I_arm + I_e^d) and, with I_c < 0, less inertia and the port's
  negative damping (Re Z < 0, §2.2.3).
* Co-contraction, the defensive strategy §2.3.1 expects of people facing unfamiliar, unstable
  dynamics (impedance control of the limb, Burdet et al., Nature 2001; Franklin et al. 2003):
  the co-activated muscles' viscosity and stiffness, ``c·(K_cc θ + B_cc θ̇)`` of opposing
  torque. Its learnt level makes up a share ``cc_share`` of the damping its model has learnt
  the leg lost to the exoskeleton (``cc_share·max(0, b_h − b_hat)/B_cc``). So a person
  restores part of the damping it is used to, and ``cc_share`` is its strategy: below 1 it
  uses some of the exoskeleton's energy, above 1 it damps more than it lost. The level follows
  that target within a swing (``cc_s`` = 0.5 s; the model is what learns slowly).
  **Calibrated against the paper**: with 2 s the level stayed up through the catch-up of catch
  trial #11, and #11 / #10 was 0.912-0.945 on seeds 101-601; with 0.5 s it was 0.941-0.971
  (the paper 0.96), everything else within a point or two. Because the level comes from the
  learnt model, it is there from the start of the next trial (anticipated, not a reflex to
  braking) and goes as the model relearns a leg that lost nothing (a catch trial, §3.3). How
  much of it acts scales with the drive: antagonists are co-activated in proportion to the
  agonists' activation (the "common drive" of agonist and antagonist, De Luca & Mambrito,
  J. Neurophysiol. 1987), so ``c`` = level ×
  ``min(1, a⁺/(CC_DRIVE_FULL·a_max))``: all of it while sprinting, little while the
  exoskeleton swings the leg. ``CC_DRIVE_FULL`` = 0.5 is ours. K_cc = 6 N·m/rad and B_cc =
  0.8 N·m·s/rad at full co-contraction are ours too: a modest co-contraction (knee stiffness
  under voluntary co-contraction reaches tens of N·m/rad). It keeps the simulated person from
  using the negative damping fully in the catch-up, as the paper's subjects did not (ASSIST
  slower than UNCOUPLED, §3.1).
* Perceived difficulty reversing the leg (calibration, §2.3.1): the share of *all* muscle power
  spent braking (co-contraction included), averaged over ~2 s. As I_c grows more negative the
  exoskeleton's negative damping (Re Z < 0, §2.2.3) outgrows the leg's own, the subject brakes
  and stiffens, and it reports difficulty when that share passes its threshold for 1 s, judged
  only after the first 5 s of a trial (the start-up from rest needs braking whatever I_c is).
  The per-subject threshold is drawn in :mod:`.population`, a property of the simulated person.
"""

from __future__ import annotations

import math
import random

from . import person
from .noise import Gauss
from .person import SubjectParams  # noqa: F401 - read as subject.SubjectParams

LEARN_FROM = 0.05  # (rad/s)²: the internal model learns once the leg swings
I_HAT_MIN, I_HAT_MAX, B_HAT_MAX = 0.1, 3.0, 3.0  # bounds of the internal model
DRIVE_PER_DAMPING = math.pi / (2.0 * math.sqrt(2.0))  # RMS / mean |ω| of a sinusoid
CC_DRIVE_FULL = 0.5  # drive, as a share of a_max, at which the learnt co-contraction is all there
DRIVE_LEAD = 0.5  # the drive's phase lead over the leg's velocity at full effort, rad
PERCEIVE_EVERY = 10  # steps between updates of the slow percepts (braking shares, co-contraction)


class Subject:
    """Muscle torque each tick from what the subject senses; see the module docstring."""

    __slots__ = ("p", "base", "trial_rng", "rng", "dt", "effort", "integ", "tau", "noise_state",
                 "prop_ms", "sprinting", "hard_time", "difficulty", "_vis", "_vi", "_nvis",
                 "sprint", "Omega_ref_seen", "t", "cocontraction", "p_brake_all",
                 "p_total_all", "_tick", "I_hat", "b_hat", "omega_prev", "total_prev")

    def __init__(self, params: SubjectParams, dt: float, seed: int):
        self.p = self.base = params
        self.dt = dt
        self.rng = Gauss(seed)
        # a stream of its own for the sprint-to-sprint variation: the motor noise stays the
        # same draw for draw whatever the trials vary
        self.trial_rng = random.Random(seed * 7919 + 1)
        self._nvis = max(1, round(params.visual_delay_s / dt))
        self.cocontraction = 0.0  # carried from trial to trial: a learnt defensive state
        self.I_hat, self.b_hat = params.leg.I_h, params.leg.b_h  # it knows its own leg
        self.start_trial(sprint=False)

    def start_trial(self, sprint: bool) -> None:
        """Begin a trial at rest: sprint (watch the cursors) or free swing (comfortable)."""
        self.sprint = sprint
        self.sprinting = sprint
        self.p = person.sprint(self.base, self.trial_rng) if sprint else self.base
        self.effort = self.integ = self.tau = self.noise_state = 0.0
        self.prop_ms = 0.0  # proprioceptive mean square velocity
        self.p_brake_all = self.p_total_all = 0.0
        self.hard_time = 0.0
        self.difficulty = False
        self._vis = [(0.0, 0.0)] * self._nvis  # delayed (e_x, own-cursor speed)
        self._vi = 0
        self.Omega_ref_seen = 0.0
        self.t = 0.0
        self._tick = 0
        self.omega_prev = self.total_prev = 0.0

    def see(self, e_x: float, cursor_speed: float, target_speed: float) -> None:
        """What is on the screen now (the subject acts on it after the visual delay)."""
        self._vis[self._vi] = (e_x, cursor_speed)
        self._vi = (self._vi + 1) % self._nvis
        self.Omega_ref_seen = target_speed

    def step(self, theta: float, omega: float, strap: float) -> float:
        """Muscle torque (N·m) for the next tick from the leg's angle, velocity, strap force."""
        p, dt = self.p, self.dt
        self.prop_ms += (dt / p.prop_tau_s) * (omega * omega - self.prop_ms)
        speed = math.sqrt(self.prop_ms)  # felt RMS velocity of the leg
        a = self.effort = self._drive(self._speed_error(speed))
        w2 = (p.leg.k_grav + p.leg.k_h) / self.I_hat  # the believed natural frequency, squared
        # the drive leads the motion, more so the harder it pushes (module docstring)
        lead = DRIVE_LEAD * min(1.0, max(0.0, a) / p.a_max) * math.sqrt(w2)
        th_ = math.tanh((omega - lead * theta) / p.w)
        s = th_ + (1.0 - abs(th_)) * (-1.0 if theta > 0.02 else 1.0)
        cmd = a * s
        if cmd * omega > 0:  # concentric: force-velocity, and no outward push past A_comfort
            cmd *= max(0.0, 1.0 - abs(omega) / p.v_max)
            if theta * omega > 0:
                cmd *= max(0.0, 1.0 - max(0.0, abs(theta) - p.A_comfort) / 0.3)
        self.noise_state += 0.1 * (self.rng() - self.noise_state)
        cmd *= 1.0 + p.noise * 3.0 * self.noise_state
        self.tau += (dt / 0.04) * (cmd - self.tau)  # activation dynamics
        c = self.cocontraction * min(1.0, max(0.0, a) / (CC_DRIVE_FULL * p.a_max))
        total = self.tau - c * (p.B_cc * omega + p.K_cc * theta)
        self._learn(theta, omega, w2)
        self.omega_prev, self.total_prev = omega, total
        self._tick += 1
        if self._tick >= PERCEIVE_EVERY:
            self._tick = 0
            self._perceive_difficulty(omega, total, PERCEIVE_EVERY * dt)
        return total

    def _speed_error(self, speed: float) -> float:
        """Wanted minus felt leg speed. Vision sets the goal in sprint trials: the target's
        speed plus a gap gain times the gap seen (a lead is corrected only by ``lead_share``
        of a lag), proprioception the felt speed; in free swing, the comfortable speed."""
        p = self.p
        if not self.sprint:
            return p.Omega_comfort - speed
        e_seen, v_seen = self._vis[self._vi]  # oldest sample = delayed view
        if self.sprinting:
            self._end_sprint_near_contact(e_seen, v_seen - self.Omega_ref_seen)
        gap = e_seen if e_seen > 0.0 else p.lead_share * e_seen
        return self.Omega_ref_seen + p.K_e * gap - speed

    def _end_sprint_near_contact(self, e_seen: float, closing: float) -> None:
        """The sprint ends when the cursors' time to contact falls under ``tau_c`` (Lee's
        tau); the drive then starts where the internal model says the target's speed holds."""
        if closing > 0.0 and e_seen < self.p.tau_c * closing:
            self.sprinting = False
            self.integ = self._drive_needed(self.Omega_ref_seen) / self.p.K_i

    def _drive(self, err: float) -> float:
        """Effort: all of ``a_max`` while sprinting; then a PI law on the speed error whose
        integral, a drive level, is never negative (a push that holds the swing), saturated
        at ``a_max`` pushing and ``-a_brake`` braking."""
        p = self.p
        if self.sprinting:
            return p.a_max
        self.integ = max(0.0, self.integ + self.dt * err)
        a = p.K_p * err + p.K_i * self.integ
        if a > p.a_max:
            a, self.integ = p.a_max, min(self.integ, p.a_max / p.K_i)
        return max(a, -p.a_brake)

    def _drive_needed(self, speed: float) -> float:
        """The drive its internal model says holds the leg at RMS ``speed``: the power the
        felt damping takes (``b_hat ω²``) from a push of mean ``|ω|`` ≈ 0.9 × RMS (a
        sinusoidal swing); none where the model has learnt negative damping."""
        return max(0.0, DRIVE_PER_DAMPING * self.b_hat * speed)

    def _learn(self, theta: float, omega: float, w2: float) -> None:
        """The internal model learns the felt inertia and damping of leg and exoskeleton from
        the motion: the residual of ``total = I_hat θ̈ + b_hat θ̇ + own gravity and stiffness``
        (θ̈ felt over one step, the torque its own), correlated with θ̈ and θ̇ and normalised by
        their mean squares, so that its time constant is ``learn_s`` of swinging (``w2``, the
        natural frequency squared its model believes, normalises the inertia's step)."""
        p, lg = self.p, self.p.leg
        if self.prop_ms < LEARN_FROM:
            return
        acc = (omega - self.omega_prev) / self.dt
        r = self.total_prev - (self.I_hat * acc + self.b_hat * omega + lg.k_grav * math.sin(theta)
                               + lg.k_h * theta)
        k = self.dt / p.learn_s
        self.I_hat = min(I_HAT_MAX, max(I_HAT_MIN, self.I_hat + k * r * acc
                                        / (w2 * self.prop_ms + 1.0)))
        self.b_hat = min(B_HAT_MAX, max(-B_HAT_MAX, self.b_hat + k * r * omega
                                        / (self.prop_ms + 0.1)))

    def _perceive_difficulty(self, omega: float, total: float, dt: float) -> None:
        """Co-contraction, and the braking share of all muscle power, co-contraction included
        (felt as difficulty reversing the leg). Sampled every PERCEIVE_EVERY steps (25 Hz),
        plenty for 2 s averages of a ~1 Hz swing."""
        p, k = self.p, dt / 2.0
        self.t += dt
        power_all = total * omega
        self.p_brake_all += k * (max(0.0, -power_all) - self.p_brake_all)
        self.p_total_all += k * (abs(power_all) - self.p_total_all)
        felt = self.p_brake_all / self.p_total_all if self.p_total_all > 1e-3 else 0.0
        # co-contraction: its viscosity makes up a share of the damping the internal model has
        # learnt the leg lost (the exoskeleton's negative damping), as fast as it is learnt
        lost = max(0.0, p.leg.b_h - self.b_hat)
        target = min(1.0, p.cc_share * lost / p.B_cc) if p.B_cc > 0.0 else 0.0
        self.cocontraction += (dt / p.cc_s) * (target - self.cocontraction)
        settled = self.t > 5.0  # judged once the swing has settled, not in the start-up
        hard = settled and felt > p.brake_threshold
        self.hard_time = self.hard_time + dt if hard else 0.0
        if self.hard_time >= 1.0:
            self.difficulty = True
