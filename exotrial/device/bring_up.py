"""The worker's rig brought up from its configuration: the backend opened, the faults a test
injects put into the part they happen in, the IMU's conversion and the sensor faults wrapped
around it. Every part is reached by its type (:class:`~.backend.OpenedRig`), never by a cast
or a member looked up by name."""

from __future__ import annotations

from ..sim import population
from ..sim.truth import PlantTruth
from .backend import OpenedRig, RigBackend, TwoAxisRig, open_backend
from .faults import FaultInjection, FaultyRig
from .imu import TwoAxisImu
from .worker_config import WorkerConfig


def bring_up(cfg: WorkerConfig) -> OpenedRig:
    """The rig of ``cfg``, opened, its injected faults in place; ``rig`` is what the loop
    runs (a wrapper where a conversion or a sensor fault changes a part of it)."""
    model, params = cfg.drive, cfg.controller
    truth = cfg.truth or PlantTruth.from_model(model)
    subject = None if cfg.nobody else population.draw(cfg.seed, cfg.spread)
    two_axis = cfg.imu is not None and cfg.imu.mode == "two_axis_linear"
    opened = open_backend(cfg.backend, truth, subject, params, cfg.seed, cfg.can,
                          realtime=cfg.clock == "realtime", two_axis_imu=two_axis,
                          sensors=cfg.sensors, imu_rate_hz=model.imu_rate_hz)
    inject(opened, cfg.inject)
    rig: RigBackend = opened.rig
    if two_axis:  # the loop sees angular acceleration, converted from the two axes
        assert isinstance(rig, TwoAxisRig), "a two-axis IMU needs imu_linear()"
        assert cfg.imu is not None and cfg.imu.radius_m is not None  # the rig file says
        rig = TwoAxisImu(rig, cfg.imu.radius_m, cfg.imu.mount_deg)
    if cfg.inject.sensor_fault:
        rig = FaultyRig(rig, cfg.inject.sensor_fault, cfg.inject.sensor_at_s)
    opened.rig = rig
    return opened


def inject(opened: OpenedRig, inj: FaultInjection) -> None:
    """Put the injected faults into the parts they happen in: a sensor that stops (can_sim:
    its frames; sim: its values), a drive's error history, a sensor's drifting zero."""
    drive, world = opened.drive, opened.world
    if inj.sensor_drop and drive is not None:  # can_sim: the simulated drive stops sending it
        drive.sensor_faults[inj.sensor_drop] = (inj.sensor_drop_kind, inj.sensor_drop_at_s)
    elif inj.sensor_drop and world is not None:
        world.drop_sensor(inj.sensor_drop, inj.sensor_drop_at_s)
    if inj.drive_errors and drive is not None and opened.can is not None:
        for code in inj.drive_errors:  # the history a serviced drive may have
            drive.log_error(code)
        opened.can.error_history = opened.can.read_error_history()  # as read at connect
    if inj.sensor_drift and world is not None:
        world.inject_drift(inj.sensor_drift, inj.sensor_drift_at_s, inj.sensor_drift_rate)
