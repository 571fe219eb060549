"""The other instruments' streams (storage/streams.py) in the NWB export: an EMG stream as an
``ElectricalSeries`` with its electrodes described (the rig file's ``lsl.record[].electrodes``),
any other as a ``TimeSeries``; each on the session's time axis, trial by trial."""

from __future__ import annotations

import numpy as np
from hdmf.backends.hdf5.h5_utils import H5DataIO
from pynwb import NWBFile, TimeSeries
from pynwb.ecephys import ElectricalSeries

from .timeline import PlacedTrial

#: a stream's unit -> its conversion to volts (ElectricalSeries are in volts)
TO_VOLTS = {"V": 1.0, "mV": 1e-3, "uV": 1e-6, "µV": 1e-6, "": 1.0}


def _entries(m: dict) -> dict[str, dict]:
    record = ((m.get("rig") or {}).get("lsl") or {}).get("record") or []
    return {e.get("name") or e.get("type"): e for e in record}


def _gathered(placed: list[PlacedTrial]) -> dict[str, tuple]:
    """Per stream: (its first record, session times, samples) over every placed trial."""
    out: dict[str, list] = {}
    for p in placed:
        t0 = float(p.trial.arrays["t"][0]) if len(p.trial.arrays["t"]) else 0.0
        for name, s in p.trial.streams.items():
            if len(s.t):
                out.setdefault(name, [s, [], []])
                out[name][1].append(p.start_time + (s.t - t0))
                out[name][2].append(s.data)
    return {k: (v[0], np.concatenate(v[1]), np.concatenate(v[2])) for k, v in out.items()}


def add_streams(nwb: NWBFile, manifest: dict, placed: list[PlacedTrial]) -> None:
    entries = _entries(manifest)
    for name, (first, t, data) in _gathered(placed).items():
        entry = entries.get(name, {})
        desc = (f"{first.type} stream {name!r} (source_id {first.source_id!r}, "
                f"{first.rate_hz:g} Hz) heard over Lab Streaming Layer, recorded with each "
                "trial; its timestamps mapped to the trial clock through LSL's time_correction")
        comp = {"compression": "gzip", "compression_opts": 1, "shuffle": True}
        if first.type.upper() == "EMG":
            _add_emg(nwb, name, first, t, data, entry, desc, comp)
            continue
        nwb.add_acquisition(TimeSeries(
            name=name, data=H5DataIO(data, **comp), unit=first.unit or entry.get("unit") or
            "unknown", timestamps=H5DataIO(t, compression="gzip"), description=desc,
            comments=f"channels: {', '.join(first.labels)}"))


def _add_emg(nwb: NWBFile, name: str, first, t: np.ndarray, data: np.ndarray, entry: dict,
             desc: str, comp: dict) -> None:
    """The EMG amplifier as a device, its electrodes in the electrodes table, the samples."""
    device = nwb.create_device(name=f"{name} amplifier", description=desc)
    group = nwb.create_electrode_group(
        name=name, description=f"surface EMG electrodes of {name}", device=device,
        location="thigh: knee flexors and extensors")
    sites = entry.get("electrodes") or {}
    if nwb.electrodes is None or "label" not in nwb.electrodes.colnames:
        nwb.add_electrode_column(name="label", description="the stream's channel label")
    first_row = len(nwb.electrodes) if nwb.electrodes is not None else 0
    for label in first.labels:
        nwb.add_electrode(group=group, location=sites.get(label, f"channel {label} (no site "
                                                                  "in the rig file)"),
                          label=label)
    region = nwb.create_electrode_table_region(
        region=list(range(first_row, first_row + len(first.labels))),
        description=f"the electrodes of {name}")
    nwb.add_acquisition(ElectricalSeries(
        name=name, data=H5DataIO(data, **comp), electrodes=region,
        timestamps=H5DataIO(t, compression="gzip"),
        conversion=TO_VOLTS.get(first.unit or entry.get("unit", ""), 1.0),
        description=desc, filtering="none (raw, as the amplifier sent it)"))
