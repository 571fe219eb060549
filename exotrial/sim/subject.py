"""A simulated subject: a leg pendulum driven by a small sensorimotor model.

What it senses, like a person: its own leg (angle, velocity, the muscle torque it produces,
the strap force of the brace on the shank) and, in sprint trials, the two cursors on the
screen (seen with a visual delay). It never reads the condition, I_c or any exoskeleton
parameter: every difference between conditions comes out of the physics in ``plant.py``.

Model (ours; the paper has none):

* Rhythm generator: muscle torque in phase with the leg's velocity,
  ``τ = a · s(θ, θ̇)``, ``s = tanh(θ̇/w) + (1-|tanh(θ̇/w)|)·(-sign θ)``. Velocity feedback is the
  simplest oscillator that locks to the leg's own natural frequency (so more inertia means
  slower swings, §3.1); the second term pushes toward the centre at each reversal and starts
  the swing from rest.
* Effort ``a`` (N·m) regulates swing vigour. Vision sets the goal, proprioception regulates
  the leg: in sprint trials the subject wants a leg speed ``Omega_ref + K_e·e_x`` (read from the
  cursors after the visual delay: catch up, then hold) and compares it with the RMS velocity it
  feels in its own leg (0.5 s averaging); in free swing it keeps a comfortable felt RMS
  velocity. A PI law, saturated at ``a_max`` for pushing and ``-a_brake`` for braking, with a
  force-velocity factor, activation dynamics (40 ms) and signal-dependent motor noise.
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
  torque, make up a share ``cc_share`` of the damping its model has learnt the leg lost to the
  exoskeleton (``c = cc_share·max(0, b_h − b_hat)/B_cc``, following with ``cc_s`` = 2 s). So
  a person restores part of the damping it is used to, and ``cc_share`` is its strategy: below
  1 it uses some of the exoskeleton's energy, above 1 it damps more than it lost. Because the
  level comes from the learnt model, it is there from the start of the next trial (anticipated,
  not a reflex to braking) and goes as the model relearns a leg that lost nothing (a catch
  trial, §3.3). K_cc = 6 N·m/rad and B_cc = 0.8 N·m·s/rad at full co-contraction are ours: a
  modest co-contraction (knee stiffness under voluntary co-contraction reaches tens of
  N·m/rad). It keeps the simulated person from using the negative damping fully, as the
  paper's subjects did not (ASSIST slower than UNCOUPLED, §3.1).
* Perceived difficulty reversing the leg (calibration, §2.3.1): the share of *all* muscle power
  spent braking (co-contraction included), averaged over ~2 s. As I_c grows more negative the
  exoskeleton's negative damping (Re Z < 0, §2.2.3) outgrows the leg's own, the subject brakes
  and stiffens, and it reports difficulty when that share passes its threshold for 1 s, judged
  only after the first 5 s of a trial (the start-up from rest needs braking whatever I_c is).
  The per-subject threshold is drawn in :mod:`.population`, a property of the simulated person.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from ..control.params import LegParams
from .noise import Gauss

LEARN_FROM = 0.05  # (rad/s)²: the internal model learns once the leg swings
I_HAT_MIN, I_HAT_MAX, B_HAT_MAX = 0.1, 3.0, 3.0  # bounds of the internal model
PERCEIVE_EVERY = 10  # steps between updates of the slow percepts (braking shares, co-contraction)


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
    cc_s: float = 2.0  # time constant of co-contraction following its target, s
    learn_s: float = 5.0  # time constant of the internal model's learning, s of swinging
    mass_kg: float = 76.5  # the person's body mass and height (the leg was built from them)
    height_m: float = 1.78

    @staticmethod
    def draw(seed: int) -> SubjectParams:
        """One person of the simulated population from a seed (:mod:`.population`)."""
        from .population import draw

        return draw(seed)


class Subject:
    """Muscle torque each tick from what the subject senses; see the module docstring."""

    __slots__ = ("p", "rng", "dt", "effort", "integ", "tau", "noise_state", "prop_ms",
                 "hard_time", "difficulty", "_vis", "_vi", "_nvis",
                 "sprint", "Omega_ref_seen", "t", "cocontraction", "p_brake_all",
                 "p_total_all", "_tick", "I_hat", "b_hat", "omega_prev", "total_prev")

    def __init__(self, params: SubjectParams, dt: float, seed: int):
        self.p, self.dt = params, dt
        self.rng = Gauss(seed)
        self._nvis = max(1, round(params.visual_delay_s / dt))
        self.cocontraction = 0.0  # carried from trial to trial: a learnt defensive state
        self.I_hat, self.b_hat = params.leg.I_h, params.leg.b_h  # it knows its own leg
        self.start_trial(sprint=False)

    def start_trial(self, sprint: bool) -> None:
        """Begin a trial at rest: sprint (watch the cursors) or free swing (comfortable)."""
        self.sprint = sprint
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
        if self.sprint:  # vision sets the goal, proprioception regulates the leg
            e_seen, _ = self._vis[self._vi]  # oldest sample = delayed view
            err = self.Omega_ref_seen + p.K_e * e_seen - speed
        else:
            err = p.Omega_comfort - speed
        self.integ += dt * err
        a = p.K_p * err + p.K_i * self.integ
        if a > p.a_max:
            a, self.integ = p.a_max, min(self.integ, p.a_max / p.K_i)
        elif a < -p.a_brake:
            a, self.integ = -p.a_brake, max(self.integ, -p.a_brake / p.K_i)
        self.effort = a
        th_ = math.tanh(omega / p.w)
        s = th_ + (1.0 - abs(th_)) * (-1.0 if theta > 0.02 else 1.0)
        cmd = a * s
        if cmd * omega > 0:  # concentric: force-velocity, and no outward push past A_comfort
            cmd *= max(0.0, 1.0 - abs(omega) / p.v_max)
            if theta * omega > 0:
                cmd *= max(0.0, 1.0 - max(0.0, abs(theta) - p.A_comfort) / 0.3)
        self.noise_state += 0.1 * (self.rng() - self.noise_state)
        cmd *= 1.0 + p.noise * 3.0 * self.noise_state
        self.tau += (dt / 0.04) * (cmd - self.tau)  # activation dynamics
        c = self.cocontraction
        total = self.tau - c * (p.B_cc * omega + p.K_cc * theta)
        self._learn(theta, omega)
        self.omega_prev, self.total_prev = omega, total
        self._tick += 1
        if self._tick >= PERCEIVE_EVERY:
            self._tick = 0
            self._perceive_difficulty(omega, total, PERCEIVE_EVERY * dt)
        return total

    def _learn(self, theta: float, omega: float) -> None:
        """The internal model learns the felt inertia and damping of leg and exoskeleton from
        the motion: the residual of ``total = I_hat θ̈ + b_hat θ̇ + own gravity and stiffness``
        (θ̈ felt over one step, the torque its own), correlated with θ̈ and θ̇ and normalised by
        their mean squares, so that its time constant is ``learn_s`` of swinging."""
        p, lg = self.p, self.p.leg
        if self.prop_ms < LEARN_FROM:
            return
        acc = (omega - self.omega_prev) / self.dt
        r = self.total_prev - (self.I_hat * acc + self.b_hat * omega + lg.k_grav * math.sin(theta)
                               + lg.k_h * theta)
        k = self.dt / p.learn_s
        w2 = (lg.k_grav + lg.k_h) / self.I_hat  # the believed natural frequency, squared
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
