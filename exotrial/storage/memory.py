"""A session kept in memory: the store of a simulated session that is measured and let go.

A study planner's session (design/session_task.py) is regenerated from its seed whenever it is
wanted, so writing its ~70 trials to HDF5 and reading them back is pure cost. :class:`MemoryStore`
is a :class:`~exotrial.storage.store.SessionStore` whose manifest and trials stay in memory: the
same names, attempts, values and manifest entries, and each trial as the
:class:`~exotrial.storage.reader.RecordedTrial` that reading its file would give, so the
analysis measures it with its own functions (analysis/study.measure_recorded).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from .reader import FORMAT, RecordedTrial
from .store import SessionStore, events_array
from .streams import StreamRecord


class MemoryStore(SessionStore):
    """A session's manifest and trials, in memory only (nothing is written anywhere)."""

    in_memory = True

    def __init__(self, subject: str, meta: dict):
        manifest = {"subject": subject, "created": "memory", **meta, "values": {},
                    "trials": []}
        super().__init__(Path(f"<memory>/{subject}"), manifest)
        self.recorded: list[RecordedTrial] = []

    def save_manifest(self) -> None:
        """Nothing to write: the manifest is this object's."""

    def check_free(self) -> None:
        """No disk to fill."""

    def discard(self) -> bool:
        self.recorded.clear()
        return True

    def write_spilled(self) -> list[Path]:
        return []

    def write_trial(self, plan_attrs: dict, channels: tuple, data: np.ndarray,
                    attrs: dict, events: list, streams: list[StreamRecord] | None = None) -> Path:
        """Keep one trial as its file would read back: attributes (None as ""), every channel
        as its own array, units, events."""
        name, plan_attrs = self.next_name(plan_attrs)
        path = self.folder / name
        cols = np.array(data.T)  # one copy, each channel a contiguous row (not 16 strided)
        arrays = {ch: cols[i] for i, (ch, _) in enumerate(channels)}
        units = {ch: unit for ch, unit in channels}
        kept = {"format": FORMAT, **{k: "" if v is None else v
                                      for k, v in {**plan_attrs, **attrs}.items()}}
        self.recorded.append(RecordedTrial(path, kept, arrays, units, events_array(events),
                                           {s.name: s for s in streams or []}))
        self._listed(name, plan_attrs, attrs)
        return path
