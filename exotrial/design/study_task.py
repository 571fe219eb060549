"""One simulated study reduced where its sessions ran: the study's trials table from its
sessions' measures, and its statistics for every effect (design.effects)."""

from __future__ import annotations

import pandas as pd

from ..analysis.measures import COLUMNS
from .effects import Effect, study_statistics


def trials_table(sessions: list[dict]) -> pd.DataFrame:
    """The study's trials, in seed order, as analysis.study builds them (its columns)."""
    rows = [r for s in sorted(sessions, key=lambda s: s["seed"]) for r in s["rows"]]
    table = pd.DataFrame(rows)
    for c in COLUMNS:
        if c not in table:
            table[c] = float("nan") if c not in ("catch", "missing", "session") else ""
    return table


def reduce_study(key: str, seeds: tuple[int, ...], effects: tuple[Effect, ...],
                 *sessions: dict) -> dict:
    """The study's record: its seeds, each session's measures and wall time, and the
    statistics of every effect."""
    return {"key": key, "seeds": list(seeds), "sessions": sorted(sessions,
                                                                key=lambda s: s["seed"]),
            "statistics": study_statistics(trials_table(list(sessions)), effects)}
