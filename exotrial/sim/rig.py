"""The simulated rig backend: mechanics, sensors and the simulated subject in one object.

It offers the same three calls a real rig does (read the sensors, write the torque command,
let time pass) plus ``show``, which puts the cursors in front of the simulated subject the way
the subject display puts them in front of a person.

Sensors: encoder quantised to 131 072 counts/rev; IMU sampled and held at 200 Hz with noise and
bias (on the arm when coupled; on the ankle when uncoupled, where its gyroscope gives the leg's
angular velocity, §2.3.1); torque sensor with noise. All noise from one seeded generator.
"""

from __future__ import annotations

import math

from ..control.imu_geometry import axes_from_motion
from ..control.params import LegParams
from .noise import Gauss
from .plant import Mechanics
from .subject import Subject, SubjectParams
from .truth import PlantTruth

SUBJECT_EVERY = 4  # control ticks per step of the simulated subject (250 Hz)


class SimRig:
    __slots__ = (
        "truth",
        "subject_params",
        "dt",
        "seed",
        "mech",
        "subject",
        "rng",
        "q",
        "imu_every",
        "_k",
        "acc_held",
        "gyro_held",
        "tau_cmd",
        "enabled",
        "trial_count",
        "tau_mus",
        "_screen",
        "waiting",
        "drop_torque_at",
        "drop_imu_at",
        "_torque_t",
        "_imu_t",
        "_tau_s_held",
        "drift",
        "nobody",
        "axes",
        "still",
    )

    name = "sim"
    fault: str | None = None  # the simulated rig has no faults of its own (the CAN rig does)
    bus_load: dict = {}  # no bus
    error_history: list[int] | None = None  # no drive dictionary

    def __init__(self, truth: PlantTruth, subject: SubjectParams | None, dt: float, seed: int):
        #: nobody on the rig (commissioning): the brace open, the arm free, no muscle torque
        self.nobody = subject is None
        subject = subject or SubjectParams(leg=LegParams())  # nobody: never stepped
        self.truth, self.subject_params, self.dt, self.seed = truth, subject, dt, seed
        self.rng = Gauss(seed * 7919 + 1)
        # the simulated person acts at 250 Hz (a neural command every 4 ms, smoothed by 40 ms
        # activation dynamics); the mechanics run at the control rate
        self.subject = Subject(subject, dt * SUBJECT_EVERY, seed)
        self.q = 2 * math.pi / truth.counts_per_rev
        self.imu_every = max(1, round(1.0 / (truth.imu_rate_hz * dt)))
        self.trial_count = 0
        #: fault injection: from this time in each trial a sensor delivers nothing new
        self.drop_torque_at = self.drop_imu_at = math.inf
        #: fault injection: a sensor's zero drifts from a time in each trial, {sensor: (at_s,
        #: rate per s)}: "imu" in rad/s² per s (a bias ramp), "torque" in N·m per s
        self.drift: dict[str, tuple[float, float]] = {}
        self.axes = (0.0, 0.0)  # the motion at the IMU's newest sample (θ, θ̇), for imu_linear
        self.start_trial(coupled=True, sprint=False)

    def start_trial(self, coupled: bool, sprint: bool) -> None:
        """Leg at rest hanging; the drive enabled only when coupled."""
        self.mech = Mechanics(self.truth, self.subject_params.leg, coupled)
        if self.nobody:  # the arm alone: nothing at the brace
            self.mech.dr = self.truth.model_copy(update={"k_b": 0.0, "b_b": 0.0})
        self.subject.start_trial(sprint)
        self._k = 0
        self.acc_held = self.gyro_held = 0.0
        self.tau_cmd = self.tau_mus = 0.0
        self._screen = (0.0, 0.0, 0.0)
        self.enabled = coupled
        self.trial_count += 1
        self.waiting = False
        self.still = False
        self._torque_t = self._imu_t = 0.0
        self._tau_s_held = 0.0

    def read(self) -> tuple[float, float, float, float]:
        """(encoder angle rad, sensor torque N·m, IMU acceleration rad/s², IMU gyro rad/s)."""
        m, d, g = self.mech, self.truth, self.rng
        t = self._k * self.dt
        if self._k % self.imu_every == 0 and t < self.drop_imu_at:
            self._imu_t = t
            if m.coupled:
                self.acc_held = m.acc + d.imu_acc_bias + g(0.0, d.imu_acc_noise)
                self.gyro_held = m.om + g(0.0, d.imu_gyro_noise)
            else:
                self.acc_held = m.acc_h + d.imu_acc_bias + g(0.0, d.imu_acc_noise)
                self.gyro_held = m.om_h + g(0.0, d.imu_gyro_noise)
            self.acc_held = d.imu_gain * (self.acc_held + self._drifted("imu", t))
            # the motion the two-axis IMU samples (its axes are worked out if asked for)
            self.axes = (m.th, m.om) if m.coupled else (m.th_h, m.om_h)
        theta = round(d.encoder_gain * m.th / self.q) * self.q
        if t < self.drop_torque_at:
            self._torque_t = t
            self._tau_s_held = (d.torque_gain * (m.tau_s + g(0.0, d.torque_noise)
                                                 + self._drifted("torque", t))
                                if m.coupled else 0.0)
        return theta, self._tau_s_held, self.acc_held, self.gyro_held

    def keep_still(self) -> None:
        """The subject is asked to keep the leg still for this trial (a tare): no muscle
        torque; the leg and the arm hang."""
        self.still = True
        self.tau_mus = 0.0

    def imu_linear(self) -> tuple[float, float]:
        """The two-axis IMU's newest sample (f_x, f_y), m/s² (rigs with ``imu: two_axis``):
        the held angular acceleration (noise, bias, wiring and all) at its radius, with gravity
        and the centripetal term of the motion it was sampled at."""
        d = self.truth
        return axes_from_motion(*self.axes, self.acc_held, d.imu_radius_m, d.imu_mount_deg)

    def _drifted(self, sensor: str, t: float) -> float:
        at, rate = self.drift.get(sensor, (math.inf, 0.0))
        return rate * (t - at) if t > at else 0.0

    def sensor_ages(self) -> tuple[float, float, float]:
        """How old the torque sensor's, the IMU's and the encoder's newest values are, s (call
        after read); the encoder is read every tick."""
        t = self._k * self.dt
        return t - self._torque_t, t - self._imu_t, 0.0

    def write(self, tau: float) -> None:
        """Torque command at the arm (N·m); ignored while the drive is disabled."""
        self.tau_cmd = tau if self.enabled else 0.0

    def disable(self) -> None:
        self.enabled = False
        self.tau_cmd = 0.0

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
        self.mech.dr = self.mech.dr.model_copy(update={"k_b": 0.0, "b_b": 0.0})

    def show(self, e_x: float, cursor_speed: float, target_speed: float) -> None:
        self._screen = (e_x, cursor_speed, target_speed)

    def advance(self) -> None:
        """Let one period pass: the subject looks and acts (every 4 ms), the mechanics move.
        Between trials (``waiting``, e.g. a simulated CiA 402 drive's idle SYNCs) nothing does."""
        if self.waiting:
            return
        m = self.mech
        if self._k % SUBJECT_EVERY == 0 and not (self.nobody or self.still):
            self.subject.see(*self._screen)
            self.tau_mus = self.subject.step(m.th_h, m.om_h, m.tau_b)
        m.step(self.tau_cmd, self.tau_mus, self.dt)
        self._k += 1

    @property
    def difficulty(self) -> bool:
        """The simulated subject's report of difficulty reversing the leg (calibration)."""
        return self.subject.difficulty
