"""A design: which studies are simulated, with which subjects' seeds.

Seeds: the design's studies come in rounds; round ``k`` holds one study of each subject count
(in the order given), each with its own block of consecutive seeds, so no seed is used twice
in the design, and a study keeps its seeds when more studies are asked for later (resumed
results stay valid). Study ``k`` at count ``n_i``: seeds ``seed + k·S + (n_1 + … + n_{i-1})``
onwards, ``S`` the sum of the counts.
"""

from __future__ import annotations

import hashlib
import json
from dataclasses import asdict, dataclass, field

from .effects import Effect

#: the first seed of a design, off every seed set the population was calibrated or held
#: against (101-606, 1001-1006, 2201-2206, 5001-5706)
FIRST_SEED = 100_001


@dataclass(frozen=True)
class StudyPlan:
    subjects: int
    index: int  # the round
    seeds: tuple[int, ...]

    @property
    def key(self) -> str:
        return f"n{self.subjects:03d}-k{self.index:05d}"


@dataclass(frozen=True)
class DesignPlan:
    """What a design simulates (protocol and rig as text, so a remote worker needs neither
    file) and what it tests."""

    protocol_name: str
    protocol_text: str
    rig_name: str
    rig_text: str
    subjects: tuple[int, ...]
    studies: int
    effects: tuple[Effect, ...]
    alpha: float = 0.05
    seed: int = FIRST_SEED
    spread: float = 1.0
    software: dict = field(default_factory=dict)

    def study_plans(self) -> list[StudyPlan]:
        total = sum(self.subjects)
        out = []
        for k in range(self.studies):
            start = self.seed + k * total
            for n in self.subjects:
                out.append(StudyPlan(n, k, tuple(range(start, start + n))))
                start += n
        return out

    @property
    def sessions(self) -> int:
        return self.studies * sum(self.subjects)

    def simulation_fingerprint(self) -> str:
        """What a study's sessions depend on (not the effects or alpha, which are recomputed
        from its measures): a resumed study is reused only when this is equal."""
        key = {"protocol": self.protocol_text, "rig": self.rig_text, "spread": self.spread,
               "seed": self.seed, "subjects": list(self.subjects),
               "commit": self.software.get("commit", "")}
        return hashlib.sha256(json.dumps(key, sort_keys=True).encode()).hexdigest()[:16]

    def describe(self) -> dict:
        d = asdict(self)
        del d["protocol_text"], d["rig_text"]  # the files' text: kept in the studies' inputs
        d["effects"] = [e.name for e in self.effects]
        d["sessions"] = self.sessions
        d["fingerprint"] = self.simulation_fingerprint()
        return d
