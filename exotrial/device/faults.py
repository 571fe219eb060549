"""Faults a test injects into the worker: the record that names them, and the rig wrapper
whose sensors go bad (every other fault is a parameter of the rig it happens in)."""

from __future__ import annotations

import math
from dataclasses import dataclass

from .backend import RigBackend, RigWrapper


@dataclass(frozen=True)
class FaultInjection:
    """Faults a test injects into the worker (each off unless set)."""

    stall_at_s: float | None = None  # real time: the process is late by stall_ms at this t
    stall_ms: float = 0.0
    sensor_fault: str = ""  # "nan" | "full_scale" | "frozen": every sensor from sensor_at_s
    sensor_at_s: float = 0.0
    idle_stall_after_s: float = 0.0  # the idle loop freezes idle_stall_ms once, after this
    idle_stall_ms: float | None = None
    sensor_drop: str = ""  # "torque" | "imu": its frames stop from sensor_drop_at_s
    sensor_drop_at_s: float = 0.0
    sensor_drop_kind: str = "stop"  # can_sim: "stop", "freeze" or "delay:N" frames
    sensor_drift: str = ""  # "torque" | "imu": its zero ramps away from sensor_drift_at_s
    sensor_drift_at_s: float = 0.0
    sensor_drift_rate: float = 0.0  # per s
    drive_errors: tuple[int, ...] = ()  # can_sim: the drive's error history (0x1003)



class FaultyRig(RigWrapper):
    """Fault injection for tests: a rig whose sensors go bad at ``at_s`` of each trial."""

    def __init__(self, rig: RigBackend, kind: str, at_s: float):
        super().__init__(rig)
        self._kind, self._at = kind, at_s
        self._k, self._frozen = 0, None

    def start_trial(self, coupled: bool, sprint: bool) -> None:
        self._k, self._frozen = 0, None
        self.inner.start_trial(coupled, sprint)

    def advance(self) -> None:
        self._k += 1
        self.inner.advance()

    def read(self):
        values = self.inner.read()
        if self._k * self.inner.dt < self._at:
            return values
        if self._kind == "nan":
            return (math.nan,) + values[1:]
        if self._kind == "full_scale":
            return (values[0], 327.67) + values[2:]  # a 16-bit sensor stuck at full scale
        self._frozen = self._frozen or values  # "frozen": every sensor stops changing
        return self._frozen
