"""Rig files (YAML): which backend, and the drive's parameters, with located errors."""

from __future__ import annotations

from pathlib import Path
from typing import Literal

from pydantic import BaseModel, ConfigDict, Field, ValidationError, model_validator

from ..control.params import DriveModel
from ..protocol.bundled import resolve
from ..protocol.loader import load_model, model_vocabulary
from ..sim.truth import PlantTruth
from .can_rig import CanSettings


class SimSection(BaseModel):
    """What only the simulated rig has: its plant's truth, where it differs from the model."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    truth: dict[str, float] = Field(
        default_factory=dict, description="Any PlantTruth field (drive fields, brace, sensor "
        "noise) where the simulated plant differs from the `drive:` model, e.g. "
        "{I_arm: 0.23, b_arm: 0.15}. Empty: the plant is the model.")

    @model_validator(mode="after")
    def _known_fields(self) -> SimSection:
        unknown = sorted(set(self.truth) - set(PlantTruth.model_fields))
        if unknown:
            raise ValueError(f"unknown truth field(s) {unknown}; known: "
                             f"{sorted(PlantTruth.model_fields)}")
        return self


class SensorLimits(BaseModel):
    """How old a sensor's newest value may be before the loop trips SENSOR_STALE."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    torque_max_age_periods: float = Field(
        3.0, gt=0, description="Torque sensor, control periods. One lost frame is tolerated; "
        "three are not: the admittance model would integrate a frozen torque (eq. 1).")
    imu_max_age_periods: float = Field(
        2.5, gt=0, description="IMU, IMU periods (1 / drive.imu_rate_hz): one late or lost "
        "frame is tolerated, a stopped IMU is caught within 12.5 ms at 200 Hz.")


class RigFile(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)

    name: str = Field("sim", description="Rig name, recorded with every session.")
    backend: Literal["sim", "can", "can_sim"] = Field(
        "sim", description="'sim' (simulated rig), 'can' (the real rig over CAN) or 'can_sim' "
        "(the CAN code against a simulated CiA 402 drive on a virtual bus: a dry run).")
    drive: DriveModel = Field(default_factory=DriveModel, description="The controller's model "
                              "of the exoskeleton (data sheet, commissioning).")
    sim: SimSection = Field(default_factory=SimSection, description="Simulated rig only.")
    sensors: SensorLimits = Field(default_factory=SensorLimits,
                                  description="Freshness limits of the sensors.")
    can: CanSettings | None = Field(None, description="CAN settings (backend can, can_sim).")

    @model_validator(mode="after")
    def _can_needs_settings(self) -> RigFile:
        if self.backend == "can" and self.can is None:
            raise ValueError("backend 'can' needs a 'can:' section (interface, channel, node_id)")
        return self

    def plant_truth(self) -> PlantTruth:
        """The simulated plant: the model with the rig file's ``sim.truth`` overrides."""
        return PlantTruth.from_model(self.drive, **self.sim.truth)

    @model_validator(mode="after")
    def _truth_valid(self) -> RigFile:
        try:  # range checks of every truth field, as for drive:
            self.plant_truth()
        except ValidationError as e:
            bad = "; ".join(f"sim.truth.{'.'.join(map(str, x['loc']))}: {x['msg']}"
                            for x in e.errors())
            raise ValueError(bad) from None
        return self


def load_rig(path: str | Path) -> RigFile:
    """Load a rig file (a path, or a bundled rig's name); raise ProtocolError listing every
    problem with file:line:column."""
    return load_model(resolve("rigs", path), RigFile, model_vocabulary(RigFile), "rig file")
