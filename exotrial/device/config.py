"""From a rig file to what the worker process is started with: the safety's limits and the
worker's configuration. One mapping, used by the session runner and by commissioning."""

from __future__ import annotations

from ..control.params import ControllerParams
from .limits import SafetyLimits
from .rigfile import RigFile, read_record
from .worker import WorkerConfig


def safety_limits(rig: RigFile, ctl: ControllerParams, torque_limit: float, angle_min: float,
                  angle_max: float, velocity_limit: float) -> SafetyLimits:
    """The limits a run needs (the protocol's, or commissioning's own), the rig's torque
    ceiling and sensor limits applied: a run may lower the drive's torque limit, never raise
    it."""
    fresh = rig.sensors
    return SafetyLimits(torque_limit=min(torque_limit, rig.drive.torque_limit),
                        angle_min=angle_min, angle_max=angle_max,
                        velocity_limit=velocity_limit,
                        torque_max_age_s=fresh.torque_max_age_periods * ctl.dt,
                        imu_max_age_s=fresh.imu_max_age_periods / rig.drive.imu_rate_hz,
                        imu_disagree_max=fresh.imu_disagree_max,
                        torque_disagree_max=fresh.torque_disagree_max,
                        plausible_for_s=fresh.disagree_for_ms / 1000.0)


def worker_config(rig: RigFile, ctl: ControllerParams, limits: SafetyLimits, seed: int,
                  clock: str, rig_file: str = "", nobody: bool = False,
                  spread: float = 1.0) -> WorkerConfig:
    """The worker's configuration; the commissioning record the rig file names is read here
    (the worker judges it against the drive that answers)."""
    record_file = rig.can.commissioned if rig.can else None
    return WorkerConfig(rig.drive, ctl, limits, seed, clock, rig.backend, can=rig.can,
                        truth=rig.plant_truth(), rig_file=rig_file, nobody=nobody, imu=rig.imu,
                        sensors=rig.sensors.sources() or None,
                        commissioning=read_record(record_file) if record_file else None,
                        commissioning_file=record_file or "", realtime_cpu=rig.realtime.cpu,
                        spread=spread)
