"""A trial's recordings of other instruments (an EMG amplifier, motion capture) heard over Lab
Streaming Layer (exotrial/lsl): each a group ``streams/<name>`` of the trial's HDF5 file, its
samples' times on the trial's clock (docs/data.md, "Streams beside the trial")."""

from __future__ import annotations

import json
from dataclasses import dataclass, field

import h5py
import numpy as np


@dataclass
class StreamRecord:
    """One stream's samples during one trial.

    ``t``: each sample's time on the trial clock, s (the stream's own timestamps mapped through
    LSL's ``time_correction``: ``attrs["clock_offset_s"]`` and its uncertainty); ``data``:
    samples × channels. ``attrs`` also says whether the stream stopped before the trial ended
    (``stopped_at_s``, NaN when it did not)."""

    name: str
    type: str
    source_id: str
    rate_hz: float
    labels: list[str]
    unit: str
    t: np.ndarray
    data: np.ndarray
    attrs: dict = field(default_factory=dict)

    @property
    def stopped(self) -> bool:
        return bool(np.isfinite(self.attrs.get("stopped_at_s", np.nan)))

    def channel(self, label: str) -> np.ndarray:
        """One channel's samples by its label (KeyError names the labels there are)."""
        if label not in self.labels:
            raise KeyError(f"stream {self.name!r} has no channel {label!r} "
                           f"(it has {', '.join(self.labels)})")
        return self.data[:, self.labels.index(label)]

    def meta(self) -> dict:
        """Everything but the samples, as plain data (a spill file's, a manifest's)."""
        return {"name": self.name, "type": self.type, "source_id": self.source_id,
                "rate_hz": self.rate_hz, "labels": list(self.labels), "unit": self.unit,
                "attrs": {k: (float(v) if isinstance(v, np.floating) else v)
                          for k, v in self.attrs.items()}}

    @classmethod
    def from_meta(cls, meta: dict, t: np.ndarray, data: np.ndarray) -> StreamRecord:
        return cls(meta["name"], meta["type"], meta["source_id"], float(meta["rate_hz"]),
                   list(meta["labels"]), meta["unit"], t, data, dict(meta["attrs"]))


def write_streams(f: h5py.File, streams: list[StreamRecord], opts: dict) -> None:
    """Each stream as ``streams/<name>``: datasets ``t`` and ``data``, the rest as attributes."""
    if not streams:
        return
    g = f.create_group("streams")
    for s in streams:
        sg = g.create_group(s.name)
        sg.create_dataset("t", data=np.asarray(s.t, dtype=float), **opts)
        sg.create_dataset("data", data=np.asarray(s.data, dtype=np.float32).reshape(
            len(s.t), len(s.labels)), **opts)
        sg.attrs["meta"] = json.dumps(s.meta())


def read_streams(f: h5py.File) -> dict[str, StreamRecord]:
    """The file's streams by name ({} in a file without any)."""
    if "streams" not in f:
        return {}
    out = {}
    for name, sg in f["streams"].items():
        out[name] = StreamRecord.from_meta(json.loads(sg.attrs["meta"]), sg["t"][()],
                                           sg["data"][()])
    return out
