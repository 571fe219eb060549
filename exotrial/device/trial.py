"""One trial of the control loop: sensors -> controller -> safety -> drive, plus the task.

The same :meth:`TrialLoop.tick` runs under the real-time clock of the worker and in the
as-fast-as-possible mode of headless simulation. Each tick produces one sample row of
:data:`CHANNELS`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..channels import CH, CHANNELS  # noqa: F401 - read as trial.CHANNELS by the session
from ..control.controller import Controller
from ..taskmath import SprintTask
from .backend import RigBackend
from .plausibility import Plausibility
from .safety import RIG, Safety


@dataclass(frozen=True)
class TrialSpec:
    """What the worker needs to run one trial (resolved from a TrialPlan by the session)."""

    duration_s: float
    coupled: bool
    sprint: bool
    ic_profile: tuple[tuple[float, float], ...]  # (t_start_s, I_c) pairs
    Omega_ref: float  # rad/s; 0 in free swing
    rms_window_s: float
    #: commissioning: the torque command at the arm, N·m, one value per tick, sent open loop
    #: (the controller's observer still runs for the safety's velocity; I_c is 0). The safety
    #: limits all apply; the sensors' cross-check does not (finding a mis-wired sensor is the
    #: point of the run, and the torque stays within a few N·m).
    excitation: tuple[float, ...] | None = None
    #: the sensors' zero, subtracted from every reading (the session's tare, taken at rest)
    tau_offset: float = 0.0  # N·m, torque sensor
    imu_bias: float = 0.0  # rad/s², IMU angular acceleration
    rest: bool = False  # the subject keeps still (a tare); a simulated one is told to


class TrialLoop:
    """State of one running trial; ``tick()`` once per control period."""

    def __init__(self, spec: TrialSpec, rig: RigBackend,
                 controller: Controller, safety: Safety, dt: float):
        self.spec, self.rig, self.ctl, self.safety, self.dt = spec, rig, controller, safety, dt
        self.n = round(spec.duration_s / dt)
        self.k = 0
        self.t = 0.0
        self.task = SprintTask(spec.Omega_ref, spec.rms_window_s, dt)
        self._switch = list(spec.ic_profile[1:])  # pending I_c switches
        self.I_c = spec.ic_profile[0][1]
        self.theta_imu = 0.0  # UNCOUPLED: leg angle from the ankle gyroscope
        self.events: list[tuple[int, str, float]] = []  # (sample index, what, value)
        #: sensor freshness over the trial: ticks with a new torque / IMU value, oldest ages
        self._fresh = [0, 0, 0.0, 0.0]
        rig.start_trial(spec.coupled, spec.sprint)
        if spec.rest:
            rig.keep_still()
        th, tau_s, _acc, _gyro = rig.read()
        tau_s -= spec.tau_offset
        controller.reset(th, 0.0, tau_s)
        controller.I_c = self.I_c if spec.coupled else 0.0
        d = controller.d
        self.plausibility = Plausibility(d.J_d, d.b_m, dt, th, d.check_sos)

    @property
    def done(self) -> bool:
        return self.k >= self.n

    def tick(self, period: float | None = None) -> tuple:
        """One control period; ``period`` is the real elapsed time since the last tick."""
        dt = self.dt if period is None else period
        t = self.k * self.dt
        if self._switch and t >= self._switch[0][0] - 1e-9:
            self.I_c = self._switch.pop(0)[1]
            self.events.append((self.k, "I_c", self.I_c))
        rig, ctl = self.rig, self.ctl
        theta, tau_s, acc, gyro = rig.read()
        tau_s, acc = tau_s - self.spec.tau_offset, acc - self.spec.imu_bias
        fault = rig.fault  # a backend's own fault (CAN: heartbeat, EMCY ...)
        if fault and self.safety.tripped is None:
            self.safety.trip(RIG, t)
            if (trip := self.safety.tripped) is not None:
                trip.detail = fault
        age_tau, age_imu, age_pos = rig.sensor_ages()
        f = self._fresh
        if age_tau == 0.0:
            f[0] += 1
        elif age_tau > f[2]:
            f[2] = age_tau
        if age_imu == 0.0:
            f[1] += 1
        elif age_imu > f[3]:
            f[3] = age_imu
        self.safety.stale(t, self.spec.coupled, age_tau, age_imu)
        ex = self.spec.excitation
        if ex is not None:  # commissioning: open loop, the observer told what was sent
            ctl.correct(theta if age_pos == 0.0 else None)
            tau, omega, tau_ic = (ex[self.k] if self.k < len(ex) else 0.0), ctl.omega_hat, 0.0
        elif self.spec.coupled:
            ctl.I_c = self.I_c
            # no new position this tick (its answer late): the observer predicts only
            tau = ctl.step(theta if age_pos == 0.0 else None, tau_s, acc)
            omega, tau_ic = ctl.omega_hat, ctl.tau_ic
        else:  # UNCOUPLED: the drive stays off; the IMU on the ankle measures the leg
            tau, omega, tau_ic = 0.0, gyro, 0.0
            # angle by integrating the gyro, leaking toward 0 with a 20 s time constant so
            # that bias cannot drift it away (the leg hangs at 0 on average)
            self.theta_imu += dt * (gyro - self.theta_imu / 20.0)
            theta = self.theta_imu
        sent = self.safety.check(t, tau, theta, omega, tau_s, tau_ic, dt)
        if ex is not None:
            ctl.predict(sent, tau_s)
        elif sent != tau and self.spec.coupled:
            ctl.resync()
        tau = sent
        if self.spec.coupled and self.spec.excitation is None:
            # no new angle this tick: the observer's prediction stands in
            self.plausibility.step(self.safety.f, t, theta if age_pos == 0.0 else ctl.theta_hat,
                                   acc, tau_s, tau)
        rig.write(tau)
        task = self.task
        Om = task.step(omega)
        rig.show(task.e_x, Om, self.spec.Omega_ref)
        rig.advance()
        self.k += 1
        self.t = t
        tau_drive = rig.drive_torque(tau)  # CAN: 0x6077 of the latest SYNC
        return (t, theta, omega, acc, tau_s, tau, tau_ic,
                self.I_c, Om, task.x_ref, task.x_h, task.e_x, ctl.adm.theta, self.safety.flags,
                dt, tau_drive)

    @property
    def fresh(self) -> dict:
        """Ticks with a new torque / IMU value, and the oldest value each had to use, s."""
        f = self._fresh
        return {"torque_new": f[0], "imu_new": f[1], "torque_age_max_s": f[2],
                "imu_age_max_s": f[3]}

    def run_fast(self, stop_when=None) -> np.ndarray:
        """Run to the end (or until ``stop_when()`` is true) as fast as possible."""
        rows = []
        while not self.done:
            rows.append(self.tick())
            if self.safety.tripped is not None or (stop_when is not None and stop_when()):
                break
        return np.array(rows, dtype=float).reshape(-1, len(CHANNELS))
