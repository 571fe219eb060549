"""Protocol files: models, YAML loading with located errors, and schedule expansion."""

from __future__ import annotations

from pathlib import Path

from .bundled import resolve
from .errors import Problem, ProtocolError
from .loader import model_vocabulary, validate_text
from .loader import read_text as _read_text
from .models import (
    IC_HARD_LIMIT_KGM2,
    AssistBlock,
    BaselineBlock,
    CalibrationBlock,
    CatchType,
    Condition,
    ControllerSettings,
    Protocol,
    TaskSettings,
    UncoupledBlock,
    semantic_problems,
)
from .schedule import IcSegment, TrialPlan, expand, expected_duration_s

VOCABULARY = model_vocabulary(Protocol)


def load_protocol(path: str | Path) -> Protocol:
    """Load and validate a protocol YAML file (a path, or a bundled protocol's name); raise
    ProtocolError listing every problem."""
    path = resolve("protocols", path)
    return parse_protocol(_read_text(path, "protocol file"), str(path))


def parse_protocol(text: str, file: str = "<protocol>") -> Protocol:
    """Validate protocol YAML text (``file`` names it in error messages)."""
    return validate_text(text, file, Protocol, VOCABULARY, semantic_problems)


def protocol_schema() -> dict:
    """JSON Schema of protocol files, generated from the models."""
    schema = Protocol.model_json_schema()
    schema["$schema"] = "https://json-schema.org/draft/2020-12/schema"
    schema["title"] = "exotrial protocol"
    return schema


__all__ = [
    "IC_HARD_LIMIT_KGM2", "AssistBlock", "BaselineBlock", "CalibrationBlock", "CatchType",
    "Condition", "ControllerSettings", "IcSegment", "Problem", "Protocol", "ProtocolError",
    "TaskSettings", "TrialPlan", "UncoupledBlock", "expand", "expected_duration_s",
    "load_protocol", "parse_protocol", "protocol_schema",
]
