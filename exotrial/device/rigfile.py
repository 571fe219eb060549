"""Rig files (YAML): which backend, and the drive's parameters, with located errors."""

from __future__ import annotations

from pathlib import Path
from typing import Literal

from pydantic import BaseModel, ConfigDict, Field, model_validator

from ..control.params import DriveParams
from ..protocol.loader import load_model, model_vocabulary
from .can_rig import CanSettings


class RigFile(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)

    name: str = Field("sim", description="Rig name, recorded with every session.")
    backend: Literal["sim", "can", "can_sim"] = Field(
        "sim", description="'sim' (simulated rig), 'can' (the real rig over CAN) or 'can_sim' "
        "(the CAN code against a simulated CiA 402 drive on a virtual bus: a dry run).")
    drive: DriveParams = Field(default_factory=DriveParams)
    can: CanSettings | None = Field(None, description="CAN settings (backend can, can_sim).")

    @model_validator(mode="after")
    def _can_needs_settings(self) -> RigFile:
        if self.backend == "can" and self.can is None:
            raise ValueError("backend 'can' needs a 'can:' section (interface, channel, node_id)")
        return self


def load_rig(path: str | Path) -> RigFile:
    """Load a rig file; raise ProtocolError listing every problem with file:line:column."""
    return load_model(path, RigFile, model_vocabulary(RigFile), "rig file")
