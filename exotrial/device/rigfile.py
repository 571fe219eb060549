"""Rig files (YAML): which backend, and the drive's parameters, with located errors."""

from __future__ import annotations

from pathlib import Path
from typing import Literal

from pydantic import BaseModel, ConfigDict, Field

from ..protocol.loader import load_model, model_vocabulary
from .params import DriveParams


class RigFile(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)

    name: str = Field("sim", description="Rig name, recorded with every session.")
    backend: Literal["sim", "can"] = Field("sim", description="'sim' or 'can' (issue #4).")
    drive: DriveParams = Field(default_factory=DriveParams)


def load_rig(path: str | Path) -> RigFile:
    """Load a rig file; raise ProtocolError listing every problem with file:line:column."""
    return load_model(path, RigFile, model_vocabulary(RigFile), "rig file")
