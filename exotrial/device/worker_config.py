"""What the device worker process is started with, and the session side's and worker's
silence limits."""

from __future__ import annotations

from dataclasses import dataclass, field

from ..bus.can_settings import CanSettings
from ..control.design import Design
from ..control.params import ControllerParams, DriveModel
from ..sim.truth import PlantTruth
from .clock import MAX_LATE_PER_1000, MAX_PERIOD_S
from .faults import FaultInjection
from .limits import SafetyLimits
from .rigfile import ImuSettings

WATCHDOG_S = 0.5  # worker side: session silent this long -> safe stop
CLIENT_TIMEOUT_S = 0.08  # session side: worker silent this long -> the operator is told (<100 ms)
DEAD_AFTER_S = 3.0  # ... and this long -> the trial is given up as lost


@dataclass
class WorkerConfig:
    drive: DriveModel  # the controller's model
    controller: ControllerParams
    limits: SafetyLimits
    seed: int = 1
    clock: str = "fast"  # "fast" | "realtime"
    backend: str = "sim"
    can: CanSettings | None = None  # backend can / can_sim
    truth: PlantTruth | None = None  # the simulated plant; None: the model itself
    rig_file: str = ""  # named in the message when the rig cannot be brought up
    nobody: bool = False  # commissioning: nobody on the rig (simulated: no subject, brace open)
    imu: ImuSettings | None = None  # angular (the default) or two_axis_linear
    sensors: dict | None = None  # the rig file's sensor sources (CAN rigs: device/sensors)
    watchdog_s: float = WATCHDOG_S
    max_period_s: float = MAX_PERIOD_S  # one period longer than this trips DEADLINE
    max_late_per_1000: int = MAX_LATE_PER_1000
    #: fault injection for tests (a dict of its fields is taken too: an unknown one is an error)
    inject: FaultInjection = field(default_factory=FaultInjection)
    #: in simulated time on the simulated rig, the compiled loop of whole trials (False: the
    #: real rig's loop, a Python tick calling the same compiled steps; tests compare the two)
    compiled: bool = True
    #: the controller's Design (control/design.py) as made by the session side (DeviceClient
    #: makes it when the config has none); None: the worker designs it (importing
    #: scipy.signal, ~0.8 s)
    design: Design | None = None
    #: the simulated population's spread of personal factors (sim/population.draw); 1: as
    #: calibrated against the paper
    spread: float = 1.0
    #: the commissioning record the rig file names (can.commissioned), its content; a
    #: session on a drive without 0x6007 starts only with a matching one (drive_watchdog)
    commissioning: dict | None = None
    commissioning_file: str = ""
    realtime_cpu: int | None = None  # rig file realtime.cpu: pin the worker, lock its memory
    #: simulated time paced to at most this many times real time (0: as fast as it goes): a
    #: dry run an operator can follow and press STOP in (exotrial-gui --pace)
    pace: float = 0.0

    def __setattr__(self, name: str, value) -> None:
        """A record given as a dict (a test's, a bench's; at construction or later) becomes
        the record, validated: an unknown field is an error here, not a setting the worker
        silently ignores."""
        record = _RECORDS.get(name)
        if record is not None and isinstance(value, dict):
            value = record(**value)
        object.__setattr__(self, name, value)


_RECORDS: dict[str, type] = {"drive": DriveModel, "controller": ControllerParams,
                             "can": CanSettings, "truth": PlantTruth, "imu": ImuSettings,
                             "limits": SafetyLimits, "design": Design, "inject": FaultInjection}
