"""A commissioning session: the rig brought up through the device worker with nobody on it,
bounded open-loop torque runs under the same safety as a trial, each run recorded to HDF5.

The worker is the one a session uses (the same backends, limits, watchdog and operator stop);
only the run differs: an ``excitation`` instead of the controller (device/trial.py). The runs go
into ``DATA/rig-<rig name>/<date-time>/`` as trial files, readable by ``exotrial.read_session``.
"""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np

from ..control.params import ControllerParams
from ..device.client import DeviceClient
from ..device.config import safety_limits, worker_config
from ..device.faults import FaultInjection
from ..device.messages import TrialEnded
from ..device.rigfile import RigFile, load_rig
from ..device.trial import CHANNELS, TrialSpec
from ..device.trial_timing import loop_timing
from ..protocol.bundled import resolve
from ..provenance import software
from ..storage import SessionStore
from ..trips import outcome

#: the angle limits of a commissioning run (the protocol defaults' soft limits); the arm swings
#: far less (each signal is sized for a share of them)
ANGLE_MIN, ANGLE_MAX = -1.0, 1.4
VELOCITY_LIMIT = 6.0  # rad/s: half a trial's; the free arm under 2 N·m stays below 3


def default_clock(rig: RigFile) -> str:
    """A real drive runs in real time; the simulated rigs default to simulated time."""
    return "realtime" if rig.backend == "can" else "fast"


class RigSession:
    """``with RigSession(rig_path, data_dir) as rs: data, info = rs.run(torque, "CHECK")``."""

    def __init__(self, rig_path: str | Path, data_dir: str | Path, torque_cap: float,
                 clock: str | None = None, seed: int = 1, inject: dict | None = None):
        self.rig_path = resolve("rigs", rig_path)
        self.rig: RigFile = load_rig(self.rig_path)
        self.clock = clock or default_clock(self.rig)
        self.ctl = ControllerParams()
        # a little above the cap: the signal reaches it, a fault beyond it trips
        self.limits = safety_limits(self.rig, self.ctl, 1.5 * torque_cap, ANGLE_MIN, ANGLE_MAX,
                                    VELOCITY_LIMIT)
        cfg = worker_config(self.rig, self.ctl, self.limits, seed, self.clock,
                            str(self.rig_path), nobody=True)
        cfg.inject = FaultInjection(**(inject or {}))  # tests: an unknown fault is an error
        self.cfg = cfg
        self.data_dir = Path(data_dir)
        self.store: SessionStore | None = None
        self.device: DeviceClient | None = None
        self._seq = 0

    def __enter__(self) -> RigSession:
        self.device = DeviceClient(self.cfg)  # RigUnreachable: says which rig and why
        return self

    def __exit__(self, *exc) -> None:
        if self.device is not None:
            self.device.close()
            self.device = None

    @property
    def ready_info(self) -> dict:
        return self.device.ready_info if self.device else {}

    def _open_store(self) -> SessionStore:
        if self.store is None:
            who = "rig-" + (re.sub(r"[^A-Za-z0-9_.-]", "-", self.rig.name).strip("-.") or "rig")
            self.store = SessionStore.create(self.data_dir, who[:64], {
                "kind": "commissioning", "rig_file": str(self.rig_path),
                "rig": self.rig.model_dump(), "software_commit": software()["commit"],
                "software": software(),
                "rig_came_up": {k: self.ready_info.get(k) for k in
                                ("drive_identity", "eds", "bus_load") if self.ready_info.get(k)}})
        return self.store

    def run(self, torque: np.ndarray, condition: str) -> tuple[np.ndarray, TrialEnded, Path]:
        """Send ``torque`` (N·m per tick) open loop; return (samples, end info, trial file)."""
        dt = self.ctl.dt
        spec = TrialSpec(len(torque) * dt, True, False, ((0.0, 0.0),), 0.0, 1.0,
                         tuple(map(float, torque)))
        assert self.device is not None, "open() first"
        data, info = self.device.run_trial(spec)
        store = self._open_store()
        attrs = {"outcome": str(outcome(info.done, False, info.fault_code)),
                 "planned_duration_s": spec.duration_s, "actual_duration_s": len(data) * dt,
                 "fault": info.fault, "stop_reason": info.stop_reason,
                 "dt": dt, "clock": self.clock, "Omega_ref": 0.0, "t_c": np.nan,
                 "I_c_profile": np.array([[0.0, 0.0]]), "rms_window_s": 1.0,
                 **loop_timing(data[:, [n for n, _ in CHANNELS].index("period")], dt),
                 "missed_samples": info.missed_samples,
                 "compute_median_s": float(info.timing.get("compute_median_s", np.nan)),
                 "compute_max_s": float(info.timing.get("compute_max_s", np.nan)),
                 "policy": self.device.policy,
                 "torque_cap_Nm": float(np.max(np.abs(torque))) if len(torque) else 0.0}
        path = store.write_trial({"seq": self._seq, "block": -1, "condition": condition,
                                  "index": 1, "catch": "", "dropped": False, "coupled": True,
                                  "task": "excitation"}, CHANNELS, data, attrs,
                                 info.events)
        self._seq += 1
        return data, info, path
