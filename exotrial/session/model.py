"""A session as the runner runs it (its protocol, rig, store and schedule) and one trial's
result."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

from ..device.rigfile import RigFile
from ..protocol import Protocol, TrialPlan, expand
from ..storage import SessionStore
from ..trips import Outcome


@dataclass
class TrialResult:
    """A trial as the session saw it end: its outcome, t_c, its file and its fault."""

    plan: TrialPlan
    outcome: Outcome
    t_c: float | None
    path: Path | None
    fault: str = ""


@dataclass
class Session:
    """What a session runs: the protocol (and its text, as recorded), the rig, the store, the
    simulated subject's seed and spread; ``plans``: the expanded schedule."""

    protocol: Protocol
    protocol_text: str
    rig: RigFile
    store: SessionStore
    seed: int = 1
    spread: float = 1.0  # the simulated population's (sim/population.draw)
    plans: tuple[TrialPlan, ...] = field(init=False)

    def __post_init__(self) -> None:
        self.plans = expand(self.protocol)
