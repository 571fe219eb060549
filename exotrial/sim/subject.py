"""A simulated subject: a leg pendulum driven by a small sensorimotor model (ours; the paper has
none). It senses what a person does (its own leg, the strap, the cursors after a visual delay)
and never reads the condition or I_c. Its per-tick step is the compiled :func:`step` below;
:class:`Subject` is the named view over its state.

The model, the source or reasoning of every constant, and which seed sets calibrated which
choice: docs/simulation.md, "The subject model".
"""

from __future__ import annotations

import math
import random
from enum import auto

import numpy as np

from ..jit.compiler import njit
from ..jit.layout import Layout, array, field
from . import person
from .noise import Gauss, gauss
from .person import SubjectParams  # noqa: F401 - read as subject.SubjectParams

LEARN_FROM = 0.05  # (rad/s)²: the internal model learns once the leg swings
I_HAT_MIN, I_HAT_MAX, B_HAT_MAX = 0.1, 3.0, 3.0  # bounds of the internal model
DRIVE_PER_DAMPING = math.pi / (2.0 * math.sqrt(2.0))  # RMS / mean |ω| of a sinusoid
CC_DRIVE_FULL = 0.5  # drive, as a share of a_max, at which the learnt co-contraction is all there
DRIVE_LEAD = 0.5  # the drive's phase lead over the leg's velocity at full effort, rad
PERCEIVE_EVERY = 10  # steps between updates of the slow percepts (braking shares, co-contraction)
CENTRE_DEADBAND = 0.02  # rad: the reversal push turns toward the centre beyond this angle
PAST_COMFORT_FADE = 0.3  # rad past A_comfort over which the outward push fades to nothing
NOISE_SMOOTHING = 0.1  # per step: the motor noise is low-passed white noise...
NOISE_GAIN = 3.0  # ...scaled back to the relative size ``noise`` (its s.d. ~ 1/3 of a draw's)
ACTIVATION_S = 0.04  # muscle activation dynamics, s
FELT_AVERAGE_S = 2.0  # the braking shares are felt as 2 s averages
SETTLE_S = 5.0  # difficulty is judged once the swing has settled, not in the start-up
HARD_FOR_S = 1.0  # braking felt this long in a row is reported as difficulty
POWER_FLOOR = 1e-3  # W: below this total muscle power no braking share is felt
#: until it has caught the target, it aims this far past it, in seconds of the target's travel
#: (an interception, not an approach: docs/simulation.md, "Everyone can do the task")
AIM_PAST_S = 0.3
#: the felt inertia's share of its own leg's that :func:`felt_load` scales the push by, at
#: most and at least (the leg with the arm feels ~1.6-1.9 times the leg's; ours)
FELT_LOAD_MIN, FELT_LOAD_MAX = 0.5, 3.0
#: behind the target, a person co-contracts to restore at most this share of the damping lost
#: (more slowed the strongest co-contractors so that they missed the target in 3-4 of 11
#: ASSIST sprints: seeds 700136, 700375, 701016)
CC_SHARE_BEHIND = 1.1
#: s: a push held back under a load comes back to all of it over this time of the trial (held
#: back throughout, weak persons did not catch the target in 3-5 of 7 BASELINE sprints: seeds
#: 300101, 300114)
HOLD_BACK_S = 8.0
#: each muscle group's activation at full learnt co-contraction, as a share of its largest:
#: ours, chosen so that co-contraction shows in the simulated EMG as in people's (co-activation
#: of 10-30 % of maximum in unpractised fast knee tasks; docs/simulation.md, "Simulated EMG")
CC_ACTIVATION = 0.25

#: the person's parameters the step reads (copied in at each trial: a sprint varies them)
_PARAMS = ("a_max", "a_brake", "v_max", "w", "Omega_comfort", "K_e", "K_p", "K_i", "noise",
           "brake_threshold", "A_comfort", "prop_tau_s", "K_cc", "B_cc", "cc_share", "cc_s",
           "learn_s", "tau_c", "lead_share", "load_gain", "slack")


class Seen(Layout):
    """A row of the subject's visual delay line: what the screen showed."""

    e_x = auto()  # the cursors' distance, rad
    speed = auto()  # its own cursor's speed, rad/s


class Subj(Layout):
    """The subject's state: the person's parameters for this trial, then the model's."""

    a_max = auto()
    a_brake = auto()
    v_max = auto()
    w = auto()
    Omega_comfort = auto()
    K_e = auto()
    K_p = auto()
    K_i = auto()
    noise = auto()
    brake_threshold = auto()
    A_comfort = auto()
    prop_tau_s = auto()
    K_cc = auto()
    B_cc = auto()
    cc_share = auto()
    cc_s = auto()
    learn_s = auto()
    tau_c = auto()
    lead_share = auto()
    load_gain = auto()
    slack = auto()
    leg_b_h = auto()
    leg_k_grav = auto()
    leg_k_h = auto()
    leg_I_h = auto()
    dt = auto()
    effort = auto()
    integ = auto()
    tau = auto()
    noise_state = auto()
    prop_ms = auto()  # proprioceptive mean square velocity
    p_brake_all = auto()
    p_total_all = auto()
    hard_time = auto()
    difficulty = auto()
    vi = auto()  # the visual delay line's next slot
    Omega_ref_seen = auto()
    t = auto()
    tick = auto()
    cocontraction = auto()  # carried from trial to trial: a learnt defensive state
    sprint = auto()
    I_hat = auto()
    b_hat = auto()
    omega_prev = auto()
    total_prev = auto()
    sprinting = auto()
    behind = auto()  # it has seen its cursor behind the target's this trial
    caught = auto()  # ... and then reach it
    a_flex = auto()  # the flexors' (hamstrings') activation, 0-1: what simulated EMG shows
    a_ext = auto()  # the extensors' (quadriceps') activation, 0-1


#: what a trial starts afresh: every member but the person's parameters, the step and what is
#: carried from trial to trial (the learnt co-contraction and internal model)
_KEPT = {*(Subj[n] for n in _PARAMS), Subj.leg_b_h, Subj.leg_k_grav, Subj.leg_k_h,
         Subj.leg_I_h, Subj.dt, Subj.cocontraction, Subj.I_hat, Subj.b_hat}
_PER_TRIAL = np.array([m for m in Subj if m not in _KEPT], dtype=np.int64)


@njit(inline=True)
def see(s, vis, e_x, cursor_speed, target_speed):
    """What is on the screen now (the subject acts on it after the visual delay)."""
    vi = int(s[Subj.vi])
    vis[vi, Seen.e_x], vis[vi, Seen.speed] = e_x, cursor_speed
    s[Subj.vi] = (vi + 1) % vis.shape[0]
    s[Subj.Omega_ref_seen] = target_speed


@njit(inline=True)
def drive_needed(s, speed):
    """The drive its internal model says holds the leg at RMS ``speed``: the power the felt
    damping takes (``b_hat ω²``) from a push of mean ``|ω|`` ≈ 0.9 × RMS (a sinusoidal
    swing); none where the model has learnt negative damping."""
    return max(0.0, DRIVE_PER_DAMPING * s[Subj.b_hat] * speed)


@njit(inline=True)
def end_sprint_near_contact(s, e_seen, closing):
    """The sprint ends when the cursors' time to contact falls under ``tau_c`` (Lee's tau);
    the drive then starts where the internal model says the target's speed holds."""
    if closing > 0.0 and e_seen < s[Subj.tau_c] * closing:
        s[Subj.sprinting] = 0.0
        s[Subj.integ] = drive_needed(s, s[Subj.Omega_ref_seen]) / s[Subj.K_i]


@njit(inline=True)
def speed_error(s, vis, speed):
    """Wanted minus felt leg speed. Vision sets the goal in sprint trials: the target's speed
    plus a gap gain times the gap seen (a lead is corrected only by ``lead_share`` of a lag;
    until the cursor has reached the target, the gap is taken ``AIM_PAST_S`` of the target's
    travel beyond it), proprioception the felt speed; in free swing, the comfortable speed."""
    if s[Subj.sprint] == 0.0:
        return s[Subj.Omega_comfort] - speed
    vi = int(s[Subj.vi])
    e_seen = vis[vi, Seen.e_x]  # oldest sample = delayed view
    if s[Subj.sprinting] != 0.0:
        end_sprint_near_contact(s, e_seen, vis[vi, Seen.speed] - s[Subj.Omega_ref_seen])
    gap = e_seen if e_seen > 0.0 else s[Subj.lead_share] * e_seen
    if s[Subj.caught] == 0.0:  # an interception: aimed past the target, not at it
        if e_seen > 0.0:
            s[Subj.behind] = 1.0
            gap = e_seen + AIM_PAST_S * s[Subj.Omega_ref_seen]
        elif s[Subj.behind] != 0.0:
            s[Subj.caught] = 1.0
    return s[Subj.Omega_ref_seen] + s[Subj.K_e] * gap - speed


@njit(inline=True)
def felt_load(s):
    """How the person's push follows the inertia it feels: ``(I_hat / own leg's) **
    load_gain``, the felt inertia its internal model has learnt (never the condition), kept
    within [FELT_LOAD_MIN, FELT_LOAD_MAX] of its own leg's. ``load_gain`` 1: it pushes in
    proportion to the load (the added inertia costs it nothing but effort); 0: as it pushes
    its own leg; below 0: it holds back under a load at first; and it slacks by ``slack``
    times the share of its leg's damping it feels the device take away. A push held back
    or slackened comes back over HOLD_BACK_S of the trial (docs/simulation.md, "The
    population's spread")."""
    ratio = min(FELT_LOAD_MAX, max(FELT_LOAD_MIN, s[Subj.I_hat] / s[Subj.leg_I_h]))
    load = ratio ** s[Subj.load_gain]
    # slacking: a person lets the device do a share of the work it feels the device doing
    # (the damping its internal model has learnt the leg lost, as a share of its own)
    helped = min(1.0, max(0.0, s[Subj.leg_b_h] - s[Subj.b_hat]) / s[Subj.leg_b_h])
    load *= 1.0 - s[Subj.slack] * helped
    if load < 1.0:  # held back: less and less as the trial goes on without the target
        load = 1.0 - (1.0 - load) * max(0.0, 1.0 - s[Subj.t] / HOLD_BACK_S)
    return load


@njit(inline=True)
def drive(s, err):
    """Effort: all of its sprint's push (``a_max`` times :func:`felt_load`) while
    sprinting; then a PI law on the speed error whose integral, a drive level, is never
    negative (a push that holds the swing), saturated at ``a_max`` (or more, for one who
    pushes harder under a load) pushing and ``-a_brake`` braking. Holding back under a load
    is the sprint's: tracking, it still has all its strength (everyone catches the target)."""
    load = felt_load(s)
    if s[Subj.sprinting] != 0.0:
        return s[Subj.a_max] * load
    a_max = s[Subj.a_max] * max(1.0, load)
    s[Subj.integ] = max(0.0, s[Subj.integ] + s[Subj.dt] * err)
    a = s[Subj.K_p] * err + s[Subj.K_i] * s[Subj.integ]
    if a > a_max:
        a, s[Subj.integ] = a_max, min(s[Subj.integ], a_max / s[Subj.K_i])
    return max(a, -s[Subj.a_brake])


@njit(inline=True)
def step(s, vis, g_buf, g_i, theta, omega):
    """Muscle torque (N·m) for the next tick from the leg's angle and velocity."""
    dt = s[Subj.dt]
    s[Subj.prop_ms] += (dt / s[Subj.prop_tau_s]) * (omega * omega - s[Subj.prop_ms])
    speed = math.sqrt(s[Subj.prop_ms])  # felt RMS velocity of the leg
    a = drive(s, speed_error(s, vis, speed))
    s[Subj.effort] = a
    # the believed natural frequency, squared
    w2 = (s[Subj.leg_k_grav] + s[Subj.leg_k_h]) / s[Subj.I_hat]
    # the drive leads the motion, more so the harder it pushes (module docstring)
    lead = DRIVE_LEAD * min(1.0, max(0.0, a) / s[Subj.a_max]) * math.sqrt(w2)
    th_ = math.tanh((omega - lead * theta) / s[Subj.w])
    sgn = -1.0 if theta > CENTRE_DEADBAND else 1.0
    cmd = a * (th_ + (1.0 - abs(th_)) * sgn)
    if cmd * omega > 0:  # concentric: force-velocity, and no outward push past A_comfort
        cmd *= max(0.0, 1.0 - abs(omega) / s[Subj.v_max])
        if theta * omega > 0:
            cmd *= max(0.0, 1.0 - max(0.0, abs(theta) - s[Subj.A_comfort]) / PAST_COMFORT_FADE)
    s[Subj.noise_state] += NOISE_SMOOTHING * (gauss(g_buf, g_i, 0.0, 1.0) - s[Subj.noise_state])
    cmd *= 1.0 + s[Subj.noise] * NOISE_GAIN * s[Subj.noise_state]
    s[Subj.tau] += (dt / ACTIVATION_S) * (cmd - s[Subj.tau])  # activation dynamics
    c = s[Subj.cocontraction] * min(1.0, max(0.0, a) / (CC_DRIVE_FULL * s[Subj.a_max]))
    total = s[Subj.tau] - c * (s[Subj.B_cc] * omega + s[Subj.K_cc] * theta)
    activations(s, c)
    learn(s, theta, omega, w2)
    s[Subj.omega_prev], s[Subj.total_prev] = omega, total
    s[Subj.tick] += 1.0
    if s[Subj.tick] >= PERCEIVE_EVERY:
        s[Subj.tick] = 0.0
        perceive_difficulty(s, omega, total, PERCEIVE_EVERY * dt)
    return total


@njit(inline=True)
def activations(s, c):
    """The flexors' and extensors' activation (0-1) behind the net torque: the drive's share
    of its largest (``a_max``) on the side it pulls, plus the co-contraction's share on both
    (:data:`CC_ACTIVATION`). Positive torque extends the knee (θ > 0 is extension)."""
    drive_share = s[Subj.tau] / max(s[Subj.a_max], 1e-6)
    co = CC_ACTIVATION * c
    s[Subj.a_ext] = min(1.0, max(0.0, drive_share) + co)
    s[Subj.a_flex] = min(1.0, max(0.0, -drive_share) + co)


@njit(inline=True)
def learn(s, theta, omega, w2):
    """The internal model learns the felt inertia and damping of leg and exoskeleton from the
    motion: the residual of ``total = I_hat θ̈ + b_hat θ̇ + own gravity and stiffness`` (θ̈
    felt over one step, the torque its own), correlated with θ̈ and θ̇ and normalised by their
    mean squares, so that its time constant is ``learn_s`` of swinging (``w2``, the natural
    frequency squared its model believes, normalises the inertia's step)."""
    if s[Subj.prop_ms] < LEARN_FROM:
        return
    acc = (omega - s[Subj.omega_prev]) / s[Subj.dt]
    r = s[Subj.total_prev] - (s[Subj.I_hat] * acc + s[Subj.b_hat] * omega
                              + s[Subj.leg_k_grav] * math.sin(theta) + s[Subj.leg_k_h] * theta)
    k = s[Subj.dt] / s[Subj.learn_s]
    ms = s[Subj.prop_ms]
    s[Subj.I_hat] = min(I_HAT_MAX, max(I_HAT_MIN, s[Subj.I_hat] + k * r * acc / (w2 * ms + 1.0)))
    s[Subj.b_hat] = min(B_HAT_MAX, max(-B_HAT_MAX, s[Subj.b_hat] + k * r * omega / (ms + 0.1)))


@njit(inline=True)
def perceive_difficulty(s, omega, total, dt):
    """Co-contraction, and the braking share of all muscle power, co-contraction included
    (felt as difficulty reversing the leg). Sampled every PERCEIVE_EVERY steps (25 Hz), plenty
    for 2 s averages of a ~1 Hz swing."""
    k = dt / FELT_AVERAGE_S
    s[Subj.t] += dt
    power_all = total * omega
    s[Subj.p_brake_all] += k * (max(0.0, -power_all) - s[Subj.p_brake_all])
    s[Subj.p_total_all] += k * (abs(power_all) - s[Subj.p_total_all])
    total_all = s[Subj.p_total_all]
    felt = s[Subj.p_brake_all] / total_all if total_all > POWER_FLOOR else 0.0
    # co-contraction: its viscosity makes up a share of the damping the internal model has
    # learnt the leg lost (the exoskeleton's negative damping), as fast as it is learnt
    lost = max(0.0, s[Subj.leg_b_h] - s[Subj.b_hat])
    B_cc = s[Subj.B_cc]
    share = s[Subj.cc_share]
    if s[Subj.behind] != 0.0 and s[Subj.caught] == 0.0:  # behind the target: less defensive
        share = min(share, CC_SHARE_BEHIND)
    target = min(1.0, share * lost / B_cc) if B_cc > 0.0 else 0.0
    s[Subj.cocontraction] += (dt / s[Subj.cc_s]) * (target - s[Subj.cocontraction])
    hard = s[Subj.t] > SETTLE_S and felt > s[Subj.brake_threshold]
    s[Subj.hard_time] = s[Subj.hard_time] + dt if hard else 0.0
    if s[Subj.hard_time] >= HARD_FOR_S:
        s[Subj.difficulty] = 1.0


class Subject:
    """Muscle torque each tick from what the subject senses (see the module docstring): a
    named view over its state ``s`` (:class:`Subj`) and its visual delay line ``vis`` (rows
    of (e_x, own-cursor speed)), which the compiled :func:`step` advances."""

    __slots__ = ("_p", "base", "trial_rng", "rng", "_state", "vis")

    def __init__(self, params: SubjectParams, dt: float, seed: int):
        self.base = params
        self.rng = Gauss(seed)
        # a stream of its own for the sprint-to-sprint variation: the motor noise stays the
        # same draw for draw whatever the trials vary
        self.trial_rng = random.Random(seed * 7919 + 1)
        self._state = array(Subj, dt=dt)
        self.vis = np.zeros((max(1, round(params.visual_delay_s / dt)), len(Seen)))
        self.p = params
        self.I_hat, self.b_hat = params.leg.I_h, params.leg.b_h  # it knows its own leg
        self.start_trial(sprint=False)

    @property
    def s(self) -> np.ndarray:
        """The state array (:class:`Subj`) the compiled step advances in place."""
        return self._state

    @property
    def p(self) -> SubjectParams:
        """The person as it runs this trial (a sprint varies it around :attr:`base`)."""
        return self._p

    @p.setter
    def p(self, params: SubjectParams) -> None:
        self._p = params
        s, lg = self._state, params.leg
        for name in _PARAMS:
            s[Subj[name]] = getattr(params, name)
        s[Subj.leg_b_h], s[Subj.leg_k_grav], s[Subj.leg_k_h] = lg.b_h, lg.k_grav, lg.k_h
        s[Subj.leg_I_h] = lg.I_h

    dt = field(Subj.dt, "Step, s.")
    effort = field(Subj.effort, "Swing effort a, N·m.")
    integ = field(Subj.integ, "The drive level (the PI law's integral), rad.")
    cocontraction = field(Subj.cocontraction, "Learnt co-contraction, 0-1.")
    I_hat = field(Subj.I_hat, "The internal model's inertia, kg·m².")
    b_hat = field(Subj.b_hat, "The internal model's damping, N·m·s/rad.")
    Omega_ref_seen = field(Subj.Omega_ref_seen, "The target's speed it sees, rad/s.")
    prop_ms = field(Subj.prop_ms, "Felt mean square velocity of the leg, (rad/s)².")
    tau = field(Subj.tau, "Activated muscle torque (before co-contraction), N·m.")

    @property
    def seen(self) -> tuple[float, float]:
        """What it acts on now, the screen a visual delay ago: (e_x, own-cursor speed)."""
        row = self.vis[int(self._state[Subj.vi])]
        e, v = float(row[Seen.e_x]), float(row[Seen.speed])
        return e, v

    @property
    def difficulty(self) -> bool:
        """It reports difficulty reversing the leg (calibration's stop)."""
        return bool(self._state[Subj.difficulty])

    @property
    def sprinting(self) -> bool:
        """Still in the sprint's all-out phase."""
        return bool(self._state[Subj.sprinting])

    def start_trial(self, sprint: bool) -> None:
        """Begin a trial at rest: sprint (watch the cursors) or free swing (comfortable)."""
        self.p = person.sprint(self.base, self.trial_rng) if sprint else self.base
        s = self._state
        cocontraction, I_hat, b_hat = s[Subj.cocontraction], s[Subj.I_hat], s[Subj.b_hat]
        s[_PER_TRIAL] = 0.0
        s[Subj.cocontraction], s[Subj.I_hat], s[Subj.b_hat] = cocontraction, I_hat, b_hat
        s[Subj.sprint] = s[Subj.sprinting] = sprint
        self.vis[:] = 0.0  # delayed (e_x, own-cursor speed)

    def see(self, e_x: float, cursor_speed: float, target_speed: float) -> None:
        """What is on the screen now (the subject acts on it after the visual delay)."""
        see(self._state, self.vis, float(e_x), float(cursor_speed), float(target_speed))

    def step(self, theta: float, omega: float, strap: float = 0.0) -> float:
        """Muscle torque (N·m) for the next tick from the leg's angle and velocity (the strap
        force it feels is not used by the model)."""
        buf, i = self.rng.block(1)
        tau = step(self._state, self.vis, buf, i, float(theta), float(omega))
        self.rng.consumed(i)
        return tau
