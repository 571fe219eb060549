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
from ..jit.layout import array, field
from ..kernel.from_python import flatten, tick_from_python
from ..kernel.schedule import ic_at
from ..kernel.state import Age, Sensed, Switch, Trial, TrialArrays, new_io
from ..taskmath import SprintTask
from .backend import RigBackend
from .messages import TrialEvent
from .plausibility import Plausibility
from .safety import RIG, Safety

#: the reading's and the ages' members as plain ints: numpy indexed by an IntEnum member
#: from Python costs ~0.3 µs (its __index__), seven of them a tick
_THETA, _TAU_S, _ACC, _GYRO = (int(Sensed.theta), int(Sensed.tau_s), int(Sensed.acc),
                               int(Sensed.gyro))
_AGE_TAU, _AGE_IMU, _AGE_POS = int(Age.tau), int(Age.imu), int(Age.pos)
_OMEGA_H, _TAU_DRIVE = CH["Omega_h"], CH["tau_drive"]
_TAU_MUS, _A_FLEX, _A_EXT = CH["tau_mus"], CH["a_flex"], CH["a_ext"]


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
    """State of one running trial; ``tick()`` once per control period.

    A named view over the trial's arrays (:class:`~exotrial.kernel.state.TrialArrays`) beside
    the controller's, safety's, plausibility's and task's own bundles: :meth:`tick` reads the
    rig, runs the compiled :func:`~exotrial.kernel.tick.control_tick` over those bundles and
    talks to the rig again, so a
    real rig's CAN I/O stays here in Python around the one compiled tick that the simulated
    rig's compiled loop runs too."""

    def __init__(self, spec: TrialSpec, rig: RigBackend,
                 controller: Controller, safety: Safety, dt: float):
        self.spec, self.rig, self.ctl, self.safety, self.dt = spec, rig, controller, safety, dt
        self.n = round(spec.duration_s / dt)
        self.task = SprintTask(spec.Omega_ref, spec.rms_window_s, dt)
        switches = spec.ic_profile[1:]  # pending I_c switches, and the tick each was done at
        self.switches = np.zeros((len(switches), len(Switch)))
        for row, (t_s, I_c) in zip(self.switches, switches, strict=True):
            row[Switch.t_s], row[Switch.I_c] = t_s, I_c
        self.switched_at = np.full(len(switches), -1, dtype=np.int64)
        self._noted = 0  # switches written to events
        self.excitation = np.array(spec.excitation or (), dtype=float)
        self._state = array(Trial, dt=dt, coupled=spec.coupled,
                       excited=spec.excitation is not None, tau_offset=spec.tau_offset,
                       imu_bias=spec.imu_bias, I_c=ic_at(spec.ic_profile, 0.0))
        #: the bundle the compiled tick takes
        self.arrays = TrialArrays(self._state, self.switches, self.switched_at, self.excitation)
        self.events: list[TrialEvent] = []  # the I_c switches done, at their samples
        self.io = new_io()  # the rig's reading each tick, and its ages
        rig.start_trial(spec.coupled, spec.sprint)
        if spec.rest:
            rig.keep_still()
        th, tau_s, _acc, _gyro = rig.read()
        tau_s -= spec.tau_offset
        controller.reset(th, 0.0, tau_s)
        controller.I_c = self.I_c if spec.coupled else 0.0
        d = controller.d
        self.plausibility = Plausibility(d.J_d, d.b_m, dt, th, d.check_sos)
        #: every bundle of the tick, passed from Python each tick (the real rig's path)
        self.tick_state = flatten(self.arrays, controller.arrays, safety.arrays,
                                  self.plausibility.arrays, self.task.arrays, self.io)

    @property
    def L(self) -> np.ndarray:
        """The trial's state array (:class:`~exotrial.kernel.state.Trial`)."""
        return self._state

    @property
    def k(self) -> int:
        """Ticks done."""
        return int(self.L[Trial.k])

    @property
    def t(self) -> float:
        """Time of the last tick, s."""
        return float(self.L[Trial.t])

    I_c = field(Trial.I_c, "The inertia-compensation gain in force, kg·m² (the worker sets "
                "it on an operator's command).")
    theta_imu = field(Trial.theta_imu, "UNCOUPLED: the leg angle from the ankle gyroscope, rad.")

    @property
    def done(self) -> bool:
        return self.k >= self.n

    def tick(self, period: float | None = None) -> np.ndarray:
        """One control period; ``period`` is the real elapsed time since the last tick."""
        dt = self.dt if period is None else period
        rig = self.rig
        sensed, ages = self.io
        sensed[_THETA], sensed[_TAU_S], sensed[_ACC], sensed[_GYRO] = rig.read()
        fault = rig.fault  # a backend's own fault (CAN: heartbeat, EMCY ...)
        if fault and self.safety.tripped is None:
            self.safety.trip(RIG, self.k * self.dt)
            if (trip := self.safety.tripped) is not None:
                trip.detail = fault
        ages[_AGE_TAU], ages[_AGE_IMU], ages[_AGE_POS] = rig.sensor_ages()
        row = np.empty(len(CHANNELS))
        tau = tick_from_python(self.tick_state, float(dt), row)
        rig.write(tau)
        rig.show(self.task.e_x, row[_OMEGA_H], self.spec.Omega_ref)
        rig.advance()
        row[_TAU_DRIVE] = rig.drive_torque(tau)  # CAN: 0x6077 of the latest SYNC
        row[_TAU_MUS], row[_A_FLEX], row[_A_EXT] = rig.muscles()  # simulation truth, or NaN
        if self.L[Trial.switches] > self._noted:
            self.note_switches()
        return row

    def note_switches(self) -> None:
        """Write the scheduled I_c switches done since the last call to :attr:`events`."""
        done = int(self.L[Trial.switches])
        for j in range(self._noted, done):
            self.events.append(TrialEvent(sample=int(self.switched_at[j]), what="I_c",
                                          value=float(self.switches[j, Switch.I_c])))
        self._noted = done

    @property
    def fresh(self) -> dict:
        """Ticks with a new torque / IMU value, and the oldest value each had to use, s."""
        L = self.L
        return {"torque_new": int(L[Trial.torque_new]), "imu_new": int(L[Trial.imu_new]),
                "torque_age_max_s": float(L[Trial.torque_age_max]),
                "imu_age_max_s": float(L[Trial.imu_age_max])}

    def run_fast(self, stop_when=None) -> np.ndarray:
        """Run to the end (or until ``stop_when()`` is true) as fast as possible."""
        rows = []
        while not self.done:
            rows.append(self.tick())
            if self.safety.tripped is not None or (stop_when is not None and stop_when()):
                break
        return np.array(rows, dtype=float).reshape(-1, len(CHANNELS))
