from __future__ import annotations

import math
from enum import auto

import numpy as np

from ..control.imu_geometry import axes_from_motion
from ..control.params import LegParams
from ..jit.compiler import njit
from ..jit.layout import Layout, array, field
from ..kernel.state import Age, Sensed
from .noise import Gauss, gauss
from .plant import Mech, Mechanics, mech_step
from .subject import Subj, Subject, SubjectParams
from .subject import see as subject_see
from .subject import step as subject_step
from .truth import PlantTruth

SUBJECT_EVERY = 4  # control ticks per step of the simulated subject (250 Hz)
#: noise values one tick may draw at most: the torque sensor's and the IMU's two
DRAWS_PER_TICK = 3


class Rig(Layout):
    """The simulated rig's state: the sensors' parameters and injected faults, then the tick,
    the sensors' held values, the drive's command and what the screen shows."""

    dt = auto()
    q = auto()  # encoder quantum, rad
    encoder_gain = auto()
    imu_every = auto()  # ticks per IMU sample
    imu_bias = auto()
    imu_noise = auto()
    gyro_noise = auto()
    imu_gain = auto()
    torque_gain = auto()
    torque_noise = auto()
    active = auto()  # a subject acts (0: nobody on the rig, or told to keep still)
    drop_torque_at = auto()  # fault injection: from this time a sensor sends nothing new, s
    drop_imu_at = auto()
    torque_drift_at = auto()  # fault injection: a sensor's zero drifts from a time, s, at a
    torque_drift_rate = auto()  # rate per s (torque N·m/s; IMU rad/s² per s)
    imu_drift_at = auto()
    imu_drift_rate = auto()
    k = auto()
    acc_held = auto()
    gyro_held = auto()
    tau_cmd = auto()
    enabled = auto()
    tau_mus = auto()
    screen_e_x = auto()
    screen_speed = auto()
    screen_target = auto()
    torque_t = auto()  # time of the newest torque and IMU values, s
    imu_t = auto()
    tau_s_held = auto()
    axis_th = auto()  # the motion at the IMU's newest sample (θ, θ̇), for imu_linear
    axis_om = auto()


#: what a trial starts afresh (the parameters, injected faults and the IMU's last motion stay)
_PER_TRIAL = np.array([Rig.k, Rig.acc_held, Rig.gyro_held, Rig.tau_cmd, Rig.enabled, Rig.tau_mus,
                       Rig.screen_e_x, Rig.screen_speed, Rig.screen_target, Rig.torque_t,
                       Rig.imu_t, Rig.tau_s_held], dtype=np.int64)


@njit(inline=True)
def drifted(r, at, rate, t):
    """The injected drift of a sensor's zero at time t (none before it starts)."""
    return r[rate] * (t - r[at]) if t > r[at] else 0.0


@njit(inline=True)
def read(r, m, g_buf, g_i, out):
    """The sensors now, into ``out`` (:class:`~exotrial.kernel.state.Sensed`); the IMU
    sampled and held at its rate, on the arm when coupled, on
    the ankle when not."""
    k = int(r[Rig.k])
    t = k * r[Rig.dt]
    coupled = m[Mech.coupled] != 0.0
    if k % int(r[Rig.imu_every]) == 0 and t < r[Rig.drop_imu_at]:
        r[Rig.imu_t] = t
        if coupled:
            acc = m[Mech.acc] + r[Rig.imu_bias] + gauss(g_buf, g_i, 0.0, r[Rig.imu_noise])
            r[Rig.gyro_held] = m[Mech.om] + gauss(g_buf, g_i, 0.0, r[Rig.gyro_noise])
            r[Rig.axis_th], r[Rig.axis_om] = m[Mech.th], m[Mech.om]
        else:
            acc = m[Mech.acc_h] + r[Rig.imu_bias] + gauss(g_buf, g_i, 0.0, r[Rig.imu_noise])
            r[Rig.gyro_held] = m[Mech.om_h] + gauss(g_buf, g_i, 0.0, r[Rig.gyro_noise])
            r[Rig.axis_th], r[Rig.axis_om] = m[Mech.th_h], m[Mech.om_h]
        r[Rig.acc_held] = r[Rig.imu_gain] * (
            acc + drifted(r, Rig.imu_drift_at, Rig.imu_drift_rate, t))
    q = r[Rig.q]
    out[Sensed.theta] = np.rint(r[Rig.encoder_gain] * m[Mech.th] / q) * q
    if t < r[Rig.drop_torque_at]:
        r[Rig.torque_t] = t
        if coupled:
            r[Rig.tau_s_held] = r[Rig.torque_gain] * (
                m[Mech.tau_s] + gauss(g_buf, g_i, 0.0, r[Rig.torque_noise])
                + drifted(r, Rig.torque_drift_at, Rig.torque_drift_rate, t))
        else:
            r[Rig.tau_s_held] = 0.0
    out[Sensed.tau_s], out[Sensed.acc], out[Sensed.gyro] = (r[Rig.tau_s_held], r[Rig.acc_held],
                                                            r[Rig.gyro_held])


@njit(inline=True)
def ages(r, out):
    """How old the torque sensor's, the IMU's and the encoder's values are, s, into ``out``
    (:class:`~exotrial.kernel.state.Age`; after :func:`read`); the encoder is read every tick."""
    t = r[Rig.k] * r[Rig.dt]
    out[Age.tau], out[Age.imu], out[Age.pos] = t - r[Rig.torque_t], t - r[Rig.imu_t], 0.0


@njit(inline=True)
def write(r, tau):
    """Torque command at the arm (N·m); ignored while the drive is disabled."""
    r[Rig.tau_cmd] = tau if r[Rig.enabled] != 0.0 else 0.0


@njit(inline=True)
def show(r, e_x, cursor_speed, target_speed):
    """What the screen shows the subject now."""
    r[Rig.screen_e_x], r[Rig.screen_speed], r[Rig.screen_target] = (e_x, cursor_speed,
                                                                    target_speed)


@njit(inline=True)
def advance(r, m, s, vis, gs_buf, gs_i):
    """One period: the subject looks and acts every few ticks, the mechanics move."""
    if int(r[Rig.k]) % SUBJECT_EVERY == 0 and r[Rig.active] != 0.0:
        subject_see(s, vis, r[Rig.screen_e_x], r[Rig.screen_speed], r[Rig.screen_target])
        r[Rig.tau_mus] = subject_step(s, vis, gs_buf, gs_i, m[Mech.th_h], m[Mech.om_h])
    mech_step(m, r[Rig.tau_cmd], r[Rig.tau_mus], r[Rig.dt])
    r[Rig.k] += 1.0


class SimRig:
    """The simulated rig: a named view over its state ``r`` (:class:`Rig`), its mechanics'
    and its subject's, which the compiled functions above advance (from here on the plain
    path, inside :func:`exotrial.sim.loop.run` in simulated time)."""

    __slots__ = ("truth", "subject_params", "seed", "mech", "subject", "rng", "trial_count",
                 "waiting", "nobody", "still", "_state", "_sensed", "_ages")

    name = "sim"
    fault: str | None = None  # the simulated rig has no faults of its own (the CAN rig does)
    bus_load: dict = {}  # no bus
    error_history: list[int] | None = None  # no drive dictionary

    def __init__(self, truth: PlantTruth, subject: SubjectParams | None, dt: float, seed: int):
        #: nobody on the rig (commissioning): the brace open, the arm free, no muscle torque
        self.nobody = subject is None
        subject = subject or SubjectParams(leg=LegParams())  # nobody: never stepped
        self.truth, self.subject_params, self.seed = truth, subject, seed
        self.rng = Gauss(seed * 7919 + 1)
        # the simulated person acts at 250 Hz (a neural command every 4 ms, smoothed by 40 ms
        # activation dynamics); the mechanics run at the control rate
        self.subject = Subject(subject, dt * SUBJECT_EVERY, seed)
        d = truth
        self._state = array(
            Rig, dt=dt, q=2 * math.pi / d.counts_per_rev, encoder_gain=d.encoder_gain,
            imu_every=max(1, round(1.0 / (d.imu_rate_hz * dt))), imu_bias=d.imu_acc_bias,
            imu_noise=d.imu_acc_noise, gyro_noise=d.imu_gyro_noise, imu_gain=d.imu_gain,
            torque_gain=d.torque_gain, torque_noise=d.torque_noise, drop_torque_at=math.inf,
            drop_imu_at=math.inf, torque_drift_at=math.inf, imu_drift_at=math.inf)
        self._sensed, self._ages = np.zeros(len(Sensed)), np.zeros(len(Age))
        self.trial_count = 0
        self.start_trial(coupled=True, sprint=False)

    @property
    def r(self) -> np.ndarray:
        """The state array (:class:`Rig`) the compiled functions advance in place."""
        return self._state

    dt = field(Rig.dt, "Control period, s.")
    q = field(Rig.q, "Encoder quantum, rad.")
    acc_held = field(Rig.acc_held, "The IMU's held angular acceleration, rad/s².")
    gyro_held = field(Rig.gyro_held, "The IMU's held angular velocity, rad/s.")
    tau_cmd = field(Rig.tau_cmd, "The drive's torque command, N·m.")
    tau_mus = field(Rig.tau_mus, "The subject's muscle torque, N·m.")
    drop_torque_at = field(Rig.drop_torque_at, "Fault injection: the torque sensor goes "
                           "silent from this time in each trial, s.")
    drop_imu_at = field(Rig.drop_imu_at, "Fault injection: the IMU goes silent from this "
                        "time in each trial, s.")

    @property
    def k(self) -> int:
        """Ticks into the trial."""
        return int(self._state[Rig.k])

    @property
    def imu_every(self) -> int:
        """Ticks per IMU sample."""
        return int(self._state[Rig.imu_every])

    @property
    def enabled(self) -> bool:
        """The drive follows its commands (a simulated CiA 402 drive sets it too)."""
        return bool(self._state[Rig.enabled])

    @enabled.setter
    def enabled(self, on: bool) -> None:
        self._state[Rig.enabled] = on

    @property
    def axes(self) -> tuple[float, float]:
        """The motion at the IMU's newest sample (θ, θ̇)."""
        return float(self._state[Rig.axis_th]), float(self._state[Rig.axis_om])

    @property
    def drifting(self) -> bool:
        """A sensor drift is injected."""
        r = self._state
        return not (math.isinf(r[Rig.torque_drift_at]) and math.isinf(r[Rig.imu_drift_at]))

    def drop_sensor(self, sensor: str, at_s: float) -> None:
        """Fault injection: the sensor ("torque" or "imu") sends nothing new from ``at_s`` in
        each trial."""
        at = {"torque": Rig.drop_torque_at, "imu": Rig.drop_imu_at}[sensor]
        self._state[at] = at_s

    def inject_drift(self, sensor: str, at_s: float, rate: float) -> None:
        """Fault injection: the sensor's zero drifts from ``at_s`` in each trial at ``rate``
        per s: "imu" in rad/s² per s (a bias ramp), "torque" in N·m per s."""
        at, per_s = {"imu": (Rig.imu_drift_at, Rig.imu_drift_rate),
                     "torque": (Rig.torque_drift_at, Rig.torque_drift_rate)}[sensor]
        self._state[at], self._state[per_s] = at_s, rate

    def start_trial(self, coupled: bool, sprint: bool) -> None:
        """Leg at rest hanging; the drive enabled only when coupled."""
        self.mech = Mechanics(self.truth, self.subject_params.leg, coupled)
        if self.nobody:  # the arm alone: nothing at the brace
            self.mech.open_brace()
        self.subject.start_trial(sprint)
        r = self._state
        r[_PER_TRIAL] = 0.0  # the IMU's last motion is kept until it samples
        r[Rig.enabled] = coupled
        r[Rig.active] = not self.nobody
        self.trial_count += 1
        self.waiting = False
        self.still = False

    def read(self) -> tuple[float, float, float, float]:
        """(encoder angle rad, sensor torque N·m, IMU acceleration rad/s², IMU gyro rad/s)."""
        buf, i = self.rng.block(DRAWS_PER_TICK)
        read(self._state, self.mech.m, buf, i, self._sensed)
        self.rng.consumed(i)
        v = self._sensed
        return (float(v[Sensed.theta]), float(v[Sensed.tau_s]), float(v[Sensed.acc]),
                float(v[Sensed.gyro]))

    def keep_still(self) -> None:
        """The subject is asked to keep the leg still for this trial (a tare): no muscle
        torque; the leg and the arm hang."""
        self.still = True
        self._state[Rig.active] = 0.0
        self._state[Rig.tau_mus] = 0.0

    def imu_linear(self) -> tuple[float, float]:
        """The two-axis IMU's newest sample (f_x, f_y), m/s² (rigs with ``imu: two_axis``):
        the held angular acceleration (noise, bias, wiring and all) at its radius, with gravity
        and the centripetal term of the motion it was sampled at."""
        d = self.truth
        return axes_from_motion(*self.axes, self.acc_held, d.imu_radius_m, d.imu_mount_deg)

    def sensor_ages(self) -> tuple[float, float, float]:
        """How old the torque sensor's, the IMU's and the encoder's newest values are, s (call
        after read); the encoder is read every tick."""
        ages(self._state, self._ages)
        a = self._ages
        return float(a[Age.tau]), float(a[Age.imu]), float(a[Age.pos])

    def write(self, tau: float) -> None:
        """Torque command at the arm (N·m); ignored while the drive is disabled."""
        write(self._state, float(tau))

    def disable(self) -> None:
        self._state[Rig.enabled] = self._state[Rig.tau_cmd] = 0.0

    def idle(self) -> dict:
        """Between trials: zero torque, drive off. The simulated world waits (no simulated time
        passes and no noise is drawn), so a session stays deterministic for its seed whatever
        the wall-clock gaps; the status is its noise-free state."""
        self.disable()
        self.waiting = True
        m = self.mech
        coupled = m.coupled
        return {"theta": m.th if coupled else m.th_h, "tau_s": m.tau_s if coupled else 0.0,
                "acc": m.acc if coupled else m.acc_h, "gyro": m.om if coupled else m.om_h,
                "drive": "disabled", "bus": "simulated"}

    def reset_fault(self) -> None:
        """The simulated rig has no faults of its own to clear."""

    def drive_torque(self, commanded: float) -> float:
        """A simulated drive delivers what it is told."""
        return commanded

    def muscles(self) -> tuple[float, float, float]:
        """The simulated subject's muscle torque and activations (the truth)."""
        s = self.subject.s
        return float(self._state[Rig.tau_mus]), float(s[Subj.a_flex]), float(s[Subj.a_ext])

    def came_up(self) -> dict:
        """Nothing is configured at start-up: no drive, no dictionary, no bus."""
        return {"drive_identity": {}, "eds": {}, "watchdog": {}, "sensors": {},
                "sensor_nodes": {}, "bus": {}}

    def host_loss(self) -> dict:
        return {"ok": True, "not_applicable": "the simulated rig has no drive of its own: "
                "its torque exists only while the loop ticks (check can_sim for the CAN path)"}

    def reset_sensor_stats(self) -> None:
        """Its sensors are not frames on a bus: nothing is counted."""

    def sensor_summary(self) -> dict:
        return {}

    def close(self) -> None:
        """No bus or port to release: the drive disabled."""
        self.disable()

    def strap_off(self) -> None:
        """Fault injection: the ankle brace comes undone (nothing couples leg and arm)."""
        self.mech.open_brace()

    def show(self, e_x: float, cursor_speed: float, target_speed: float) -> None:
        show(self._state, float(e_x), float(cursor_speed), float(target_speed))

    def advance(self) -> None:
        """Let one period pass: the subject looks and acts (every 4 ms), the mechanics move.
        Between trials (``waiting``, e.g. a simulated CiA 402 drive's idle SYNCs) nothing does."""
        if self.waiting:
            return
        subject = self.subject
        buf, i = subject.rng.block(1)
        advance(self._state, self.mech.m, subject.s, subject.vis, buf, i)
        subject.rng.consumed(i)

    @property
    def difficulty(self) -> bool:
        """The simulated subject's report of difficulty reversing the leg (calibration)."""
        return self.subject.difficulty
