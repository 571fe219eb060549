"""One simulated study reduced where its sessions ran: the study's trials table from its
sessions' measures, and its statistics for every effect (design.effects)."""

from __future__ import annotations

import pandas as pd

from .effects import Effect, study_statistics


def trials_table(sessions: list[dict]) -> pd.DataFrame:
    """The study's trials, in seed order, with the columns analysis.stats reads. Kept studies
    come back from JSON with null for NaN: a measure none of whose trials had a value is then
    all None, made a float column again here."""
    rows = [r for s in sorted(sessions, key=lambda s: s["seed"]) for r in s["rows"]]
    table = pd.DataFrame(rows)
    labels = ("subject", "condition", "catch", "outcome", "dropped", "trial")
    for c in table.columns.difference(labels):
        table[c] = pd.to_numeric(table[c])
    return table


def reduce_study(key: str, seeds: tuple[int, ...], effects: tuple[Effect, ...],
                 *sessions: dict) -> dict:
    """The study's record: its seeds, each session's measures and wall time, and the
    statistics of every effect."""
    ordered = sorted(sessions, key=lambda s: s["seed"])
    return {"key": key, "seeds": list(seeds), "sessions": ordered,
            "statistics": study_statistics(trials_table(ordered), effects)}
