"""Reaction times measured on a rig, through the worker at the real-time 1 kHz clock.

For the safety report: not constants but distributions (median, p99, max) of what this rig
and this computer do, each from repeated coupled trials with the protocol's default limits:

* operator STOP -> zero torque: the wall time from the command leaving the session side to
  the first zero-torque sample (it includes the sample stream's latency: an upper bound);
* each fault the worker can be given -> zero torque, on the trial clock: a non-finite sensor
  value (NONFINITE), a sensor at full scale (SENSOR), the torque sensor or the IMU lost
  (SENSOR_STALE, from the last value it delivered): how long the trip takes to notice and the
  torque to reach zero, with the trip code checked;
* after each stop, the drive's state as the worker's idle loop reads it (disabled: a stop of
  category 0, the torque removed at once).

The drive's own stop when the host dies is measured by ``exotrial-rig check`` (the
commissioning record's host-loss row) and read from there by the report.
"""

from __future__ import annotations

import threading
import time
from dataclasses import dataclass

import numpy as np

from .. import trips
from ..channels import CH
from ..control.params import ControllerParams
from ..device.client import DeviceClient
from ..device.config import safety_limits, worker_config
from ..device.faults import FaultInjection
from ..device.messages import Command, Event, TrialEnded
from ..device.rigfile import RigFile
from ..device.trial import TrialSpec
from ..protocol.models import ControllerSettings

TRIAL_S, FAULT_AT_S = 0.8, 0.4  # each measuring trial, and when its fault (or STOP) comes
#: the faults injected (FaultInjection fields), the trip each must give
#: and, for a lost sensor, the channel whose last new value is the fault's onset
FAULTS = {"non-finite sensor value": ({"sensor_fault": "nan"}, trips.NONFINITE, ""),
          "sensor at full scale": ({"sensor_fault": "full_scale"}, trips.SENSOR, ""),
          "torque sensor lost": ({"sensor_drop": "torque"}, trips.SENSOR_STALE, "tau_s"),
          "IMU lost": ({"sensor_drop": "imu"}, trips.SENSOR_STALE, "acc")}


@dataclass
class Reaction:
    """One reaction's measurements, ms, and what each run stopped with."""

    name: str
    clock: str  # "wall" or "trial"
    ms: list[float]
    trips: list[str]
    drive_after: list[str]
    expected_trip: str

    def summary(self) -> dict:
        a = np.array(self.ms) if self.ms else np.array([np.nan])
        ok = bool(self.ms) and all(t == self.expected_trip for t in self.trips)
        return {"name": self.name, "clock": self.clock, "n": len(self.ms),
                "median_ms": float(np.median(a)), "p99_ms": float(np.percentile(a, 99)),
                "max_ms": float(a.max()), "trips": sorted(set(self.trips)),
                "expected_trip": self.expected_trip,
                "drive_after": sorted(set(self.drive_after)),
                "stop_category": 0 if ok else None, "ok": ok}


def _client(rig: RigFile, rig_file: str, inject: dict | None = None) -> DeviceClient:
    ctl = ControllerParams()
    p = ControllerSettings()
    limits = safety_limits(rig, ctl, p.torque_limit_Nm, p.angle_min_rad, p.angle_max_rad,
                           p.velocity_limit_rad_s)
    cfg = worker_config(rig, ctl, limits, 1, "realtime", rig_file=rig_file)
    if inject:
        cfg.inject = FaultInjection(**inject, sensor_at_s=FAULT_AT_S,
                                    sensor_drop_at_s=FAULT_AT_S)
    return DeviceClient(cfg)


def _spec() -> TrialSpec:
    return TrialSpec(TRIAL_S, True, True, ((0.0, -0.1),), 2.0, 1.0)


def _last_new_value(data: np.ndarray, channel: str, before_s: float) -> float | None:
    """The trial time of the last sample whose ``channel`` changed before ``before_s``: where
    a lost sensor delivered its last value (can_sim's drive counts its own time, so the
    onset is read from the data, not from the injection's time)."""
    t, x = data[:, CH["t"]], data[:, CH[channel]]
    moved = np.flatnonzero((np.diff(x) != 0.0) & (t[1:] < before_s - 1e-9))
    return float(t[moved[-1] + 1]) if len(moved) else None


def _first_zero(data: np.ndarray, after_s: float) -> float | None:
    """The trial time of the first zero-torque sample at or after ``after_s``."""
    t, tau = data[:, CH["t"]], data[:, CH["tau_cmd"]]
    hit = np.flatnonzero((t >= after_s - 1e-9) & (tau == 0.0))
    return float(t[hit[0]]) if len(hit) else None


#: the rows heard in this much wall time before a STOP map its moment onto the trial's clock
RECENT_S = 0.05


def _trial_time_at(heard: list[tuple[float, float]], wall: float) -> float | None:
    """The trial time at wall-clock moment ``wall``, from the rows heard shortly before it:
    the least delayed of them (a stall earlier in the trial skipped periods, so the trial's
    clock and the wall clock part by then; only the recent rows say where the trial is)."""
    recent = [now - t for now, t in heard if wall - RECENT_S <= now <= wall]
    return wall - min(recent) if recent else None


def _after_stop(dev: DeviceClient, out: Reaction) -> None:
    """The drive's state a few idle cycles after the stop, then the latched stop reset for
    the next run."""
    time.sleep(0.1)
    out.drive_after.append(str(dev.idle_status.get("drive", "?")))
    dev.send(Command.RESET)
    dev.wait_for(Event.RESET_DONE, 5)


def _trip_name(ended: TrialEnded) -> str:
    return trips.TRIP_NAMES.get(ended.fault_code, "none")


def stop_reaction(rig: RigFile, rig_file: str, repeats: int) -> Reaction:
    """Operator STOP -> zero torque, wall clock, ``repeats`` times."""
    out = Reaction("operator STOP -> zero torque", "wall", [], [], [],
                   trips.TRIP_NAMES[trips.OPERATOR])
    dev = _client(rig, rig_file)
    try:
        for _ in range(repeats):
            heard: list[tuple[float, float]] = []  # (wall clock, the newest row's trial time)
            sent: list[float] = []

            def on_samples(rows, heard=heard):
                heard.append((time.perf_counter(), float(rows[-1, CH["t"]])))

            def stop(sent=sent):
                sent.append(time.perf_counter())
                dev.send(Command.OPERATOR_STOP)

            timer = threading.Timer(FAULT_AT_S, stop)
            timer.start()
            data, info = dev.run_trial(_spec(), on_samples=on_samples)
            timer.join()
            out.trips.append(_trip_name(info))
            at = _trial_time_at(heard, sent[0]) if sent else None
            t_zero = _first_zero(data, at - 0.002) if at is not None else None
            if t_zero is not None and at is not None:
                out.ms.append(max(0.0, (t_zero - at) * 1e3))
            _after_stop(dev, out)
    finally:
        dev.close()
    return out


def fault_reaction(rig: RigFile, rig_file: str, name: str, repeats: int) -> Reaction:
    """One injected fault -> zero torque, trial clock, ``repeats`` times."""
    inject, code, channel = FAULTS[name]
    out = Reaction(f"{name} -> zero torque", "trial", [], [], [], trips.TRIP_NAMES[code])
    dev = _client(rig, rig_file, inject)
    try:
        for _ in range(repeats):
            data, info = dev.run_trial(_spec())
            out.trips.append(_trip_name(info))
            end = info.t_end
            onset = _last_new_value(data, channel, end) if channel else FAULT_AT_S
            t_zero = None if onset is None else _first_zero(data, onset)
            if t_zero is not None and onset is not None and not info.done:
                out.ms.append((t_zero - onset) * 1e3)
            _after_stop(dev, out)
    finally:
        dev.close()
    return out


def measure(rig: RigFile, rig_file: str, repeats: int = 5) -> list[dict]:
    """Every reaction the worker can be made to show on this rig, summarised."""
    found = [stop_reaction(rig, rig_file, repeats)]
    found += [fault_reaction(rig, rig_file, name, repeats) for name in FAULTS]
    return [r.summary() for r in found]
