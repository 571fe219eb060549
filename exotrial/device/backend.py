"""The rig backend interface: what the trial loop and the worker ask of a rig, stated once.

python-can's habit (``BusABC``): one stated contract, several backends behind it, a registry by
name with lazy imports, and one contract test suite (``tests/test_backend.py``) run against every
backend. The loop owns timing, limits and safety; a backend only reads its sensors, writes the
torque command and lets one period pass.

Backends: ``sim`` (:class:`exotrial.sim.rig.SimRig`, the simulated rig and subject), ``can``
(:class:`exotrial.device.can_rig.CanRig`, the real rig) and ``can_sim`` (the CAN rig against a
simulated CiA 402 drive on a virtual bus).

Every member the loop or the worker uses is here, so none is reached by ``getattr``: a rig
without a part (the simulated rig has no bus, no drive dictionary, no sensor hub) answers with
its empty value. :class:`RigWrapper` is the base of the rigs that change one part of another
(fault injection, the two-axis IMU's conversion): it forwards every member named here.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, Protocol, runtime_checkable

from ..bus.can_settings import CanSettings
from ..control.params import ControllerParams
from ..sim.subject import SubjectParams
from ..sim.truth import PlantTruth

if TYPE_CHECKING:
    from ..sim.can_drive import SimulatedDrive
    from ..sim.rig import SimRig
    from .can_rig import CanRig

#: (encoder angle rad, sensor torque N·m, IMU angular acceleration rad/s², IMU gyro rad/s)
Reading = tuple[float, float, float, float]

BACKENDS = ("sim", "can", "can_sim")
REPLY_FRACTION = 0.8  # of a period: the longest a real-time tick waits for the drive's answer


@runtime_checkable
class RigBackend(Protocol):
    """One rig, as the 1 kHz loop sees it."""

    name: str
    dt: float
    #: the backend's own fault (CAN: heartbeat lost, EMCY, ...), or None; the loop trips on it
    fault: str | None
    #: the bus load estimated at start-up ({} where there is no bus)
    bus_load: dict
    #: the drive's error history (CiA 301 0x1003) read at start-up, newest first; None: none
    error_history: list[int] | None

    def start_trial(self, coupled: bool, sprint: bool) -> None:
        """Get ready for a trial: the drive enabled only when coupled (UNCOUPLED: disabled)."""

    def read(self) -> Reading:
        """This tick's sensors."""

    def write(self, tau: float) -> None:
        """This tick's torque command at the arm, N·m (ignored while the drive is disabled)."""

    def show(self, e_x: float, cursor_speed: float, target_speed: float) -> None:
        """What the subject display shows (a simulated subject sees it; a person sees the GUI)."""

    def advance(self) -> None:
        """Let one control period pass (simulated physics, or the bus cycle on a real rig)."""

    def disable(self) -> None:
        """Zero torque and the drive disabled, now."""

    def sensor_ages(self) -> tuple[float, float, float]:
        """How old the torque sensor's, the IMU's and the position's newest values are, s (the
        loop trips SENSOR_STALE beyond the rig file's limits; an old position is not used to
        correct the observer)."""

    def idle(self) -> dict:
        """One period between trials: drive disabled, zero torque, the bus kept alive; returns
        the rig's status for the operator (angle, torque sensor, IMU, drive state, ...)."""

    def reset_fault(self) -> None:
        """Clear the backend's own fault if its cause is gone (CAN: CiA 402 fault reset);
        ``fault`` stays set when it could not be cleared."""

    @property
    def difficulty(self) -> bool:
        """A simulated subject's report of difficulty reversing the leg (a person: the GUI)."""

    def keep_still(self) -> None:
        """A rest trial (the sensor zero): the subject keeps the leg still (a person is asked
        by the operator; a simulated one stops pushing)."""

    def drive_torque(self, commanded: float) -> float:
        """The torque the drive reports applying this tick, N·m (CiA 402 0x6077); a rig whose
        drive reports none returns ``commanded``."""

    def muscles(self) -> tuple[float, float, float]:
        """The simulated subject's muscle torque (N·m) and its flexors' and extensors'
        activation (0-1) this tick: simulation truth, recorded so that the analysis's inverse
        dynamics and the simulated EMG can be checked; (NaN, NaN, NaN) on a rig with a person."""

    def came_up(self) -> dict:
        """What start-up configured and read back, for the manifest and the commissioning
        check: ``drive_identity``, ``eds``, ``watchdog``, ``sensors``, ``sensor_nodes``,
        ``bus`` (each {} where the rig has no such part)."""

    def host_loss(self) -> dict:
        """Commissioning, nobody on the rig: the drive's own reaction to a lost host, measured
        (``ok``, and what was timed; ``not_applicable`` where the rig has no drive of its own)."""

    def reset_sensor_stats(self) -> None:
        """Start counting the sensors' frames and rejections afresh (each trial)."""

    def sensor_summary(self) -> dict:
        """The sensors' frames, rates, latencies and rejections since the last reset ({}: the
        rig's sensors are not frames on a bus)."""

    def close(self) -> None:
        """Release the bus and the ports (the drive disabled first)."""


@runtime_checkable
class TwoAxisRig(RigBackend, Protocol):
    """A rig whose IMU delivers two linear axes (rig file ``imu: mode: two_axis_linear``)."""

    def imu_linear(self) -> tuple[float, float]:
        """The IMU's newest sample of its two axes (f_x, f_y), m/s²."""


class RigWrapper:
    """A rig that changes one part of another: every member of :class:`RigBackend` forwarded
    to ``inner``, and only those (a subclass overrides what it changes; tests/test_backend.py
    holds the list to the protocol's)."""

    def __init__(self, inner: RigBackend):
        self.inner = inner

    name = property(lambda self: self.inner.name)
    dt = property(lambda self: self.inner.dt)
    fault = property(lambda self: self.inner.fault)
    bus_load = property(lambda self: self.inner.bus_load)
    error_history = property(lambda self: self.inner.error_history)
    difficulty = property(lambda self: self.inner.difficulty)

    def start_trial(self, coupled: bool, sprint: bool) -> None:
        self.inner.start_trial(coupled, sprint)

    def read(self) -> Reading:
        return self.inner.read()

    def write(self, tau: float) -> None:
        self.inner.write(tau)

    def show(self, e_x: float, cursor_speed: float, target_speed: float) -> None:
        self.inner.show(e_x, cursor_speed, target_speed)

    def advance(self) -> None:
        self.inner.advance()

    def disable(self) -> None:
        self.inner.disable()

    def sensor_ages(self) -> tuple[float, float, float]:
        return self.inner.sensor_ages()

    def idle(self) -> dict:
        return self.inner.idle()

    def reset_fault(self) -> None:
        self.inner.reset_fault()

    def keep_still(self) -> None:
        self.inner.keep_still()

    def drive_torque(self, commanded: float) -> float:
        return self.inner.drive_torque(commanded)

    def muscles(self) -> tuple[float, float, float]:
        return self.inner.muscles()

    def came_up(self) -> dict:
        return self.inner.came_up()

    def host_loss(self) -> dict:
        return self.inner.host_loss()

    def reset_sensor_stats(self) -> None:
        self.inner.reset_sensor_stats()

    def sensor_summary(self) -> dict:
        return self.inner.sensor_summary()

    def close(self) -> None:
        self.inner.close()


@dataclass
class OpenedRig:
    """A backend as it was opened, with its parts by type (None where it has none): what the
    worker's bring-up configures and a test injects faults into, reached without a cast."""

    rig: RigBackend
    world: SimRig | None = None  #: the simulated world (sim: the rig; can_sim: the drive's)
    can: CanRig | None = None  #: the CAN rig (can, can_sim)
    drive: SimulatedDrive | None = None  #: can_sim's simulated drive


def open_backend(backend: str, truth: PlantTruth, subject: SubjectParams | None,
                 ctl: ControllerParams, seed: int, can: CanSettings | None = None,
                 realtime: bool = False, two_axis_imu: bool = False,
                 sensors: dict | None = None, imu_rate_hz: float = 200.0) -> OpenedRig:
    """Build the named backend (imported lazily: the CAN stack only when asked for).

    In real time a CAN rig waits at most 0.8 periods for the SYNC's answer. ``two_axis_imu``:
    the IMU delivers two linear axes and the rig offers ``imu_linear()``. ``sensors``: the rig
    file's sensor sources (device/sensors/spec.py; what is not named: exotrial's frames)."""
    if backend == "sim":
        from ..sim.rig import SimRig

        world = SimRig(truth, subject, ctl.dt, seed)
        return OpenedRig(rig=world, world=world)
    if backend not in BACKENDS:
        raise ValueError(f"unknown rig backend {backend!r}; known: {', '.join(BACKENDS)}")
    from .can_rig import CanRig
    from .can_sim import can_sim_rig

    settings = can or CanSettings()
    if backend == "can_sim":
        rig, drive = can_sim_rig(settings, truth, subject, ctl.dt, seed, two_axis_imu, sensors,
                                 imu_rate_hz)
        opened = OpenedRig(rig=rig, world=drive.rig, can=rig, drive=drive)
    else:
        rig = CanRig(settings, ctl.dt, sensors=sensors, two_axis=two_axis_imu,
                     imu_rate_hz=imu_rate_hz)
        rig.connect()
        opened = OpenedRig(rig=rig, can=rig)
    rig.simulated_time = not realtime
    if realtime:
        rig.reply_timeout_s = min(rig.reply_timeout_s, REPLY_FRACTION * ctl.dt)
    return opened
