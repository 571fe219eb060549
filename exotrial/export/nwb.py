"""One NWB file per session (pynwb): the subject, the rig as a Device, each channel as one
TimeSeries over the whole session, the trials table, the events and the provenance.

The channels are sampled at 1 kHz within a trial; between trials the recording pauses, so a
session's samples are regular only inside each trial. A series is written with ``rate`` when
the whole session is regular (trials back to back) and with ``timestamps`` otherwise (shared by
every channel, stored once); the trials table gives each trial's start and stop on that axis.
"""

from __future__ import annotations

import json
import uuid
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from hdmf.backends.hdf5.h5_utils import H5DataIO
from pynwb import NWBHDF5IO, NWBFile, TimeSeries
from pynwb.epoch import TimeIntervals
from pynwb.file import Subject

from .. import __version__
from ..storage import RecordedSession
from .nwb_streams import add_streams
from .timeline import TRIAL_COLUMNS, PlacedTrial, place, session_start, trial_events, trial_row

SIMULATED_BACKENDS = ("sim", "can_sim")
LOG_RESOLUTION_S = 1e-3  # the session log's times are to the ms: each entry spans its ms


def session_stem(rs: RecordedSession) -> str:
    """``sub-<subject>_ses-<session>``: the file name of a session's export (DANDI's style)."""
    return f"sub-{rs.subject}_ses-{rs.folder.name}"


@dataclass(frozen=True)
class Metadata:
    """What the lab knows and exotrial does not record: the subject's age and sex, the
    experimenter's name ("Last, First"), the institution (``--subjects``, ``--experimenter``,
    ``--institution`` of ``exotrial-export``)."""

    subjects: dict[str, dict[str, str]] = field(default_factory=dict)
    experimenter: str = ""
    institution: str = ""


#: the age written when the lab gives none: adult (the protocol is for adults, as the paper's
#: 21.3 ± 1.5 years); an ISO 8601 open range that nwbinspector and DANDI accept
DEFAULT_AGE = "P18Y/"


def build(rs: RecordedSession, placed: list[PlacedTrial], meta: Metadata | None = None
          ) -> NWBFile:
    """The session as an in-memory NWBFile."""
    meta = meta or Metadata()
    m = rs.manifest
    rig = m.get("rig") or {}
    nwb = NWBFile(
        session_description=_description(rs),
        identifier=str(uuid.uuid5(uuid.NAMESPACE_URL, f"exotrial:{rs.subject}:"
                                  f"{rs.folder.name}:{m.get('created_at', m.get('created'))}")),
        session_start_time=session_start(m), session_id=rs.folder.name,
        experimenter=[meta.experimenter] if meta.experimenter else None,
        institution=meta.institution or None,
        data_collection=f"operator id: {m['operator']}" if m.get("operator") else None,
        experiment_description=str(m.get("protocol", {}).get("description", "")) or None,
        protocol=str(m.get("protocol_text", "")) or None,
        notes=_notes(rs, placed), keywords=["exoskeleton", "inertia compensation", "knee",
                                            "sprint task", "agility"],
        related_publications=None,
        subject=_subject(rs, meta.subjects.get(rs.subject, {})),
    )
    nwb.create_device(name=str(rig.get("name") or "exoskeleton"), description=_device(m))
    _add_channels(nwb, placed)
    add_streams(nwb, m, placed)
    _add_trials(nwb, rs, placed)
    _add_events(nwb, placed)
    _add_log(nwb, rs, session_start(m))
    return nwb


def _description(rs: RecordedSession) -> str:
    m = rs.manifest
    p = m.get("protocol", {})
    return (f"exotrial session of subject {rs.subject}: protocol {p.get('name', '?')} "
            f"{p.get('version', '')} on rig {m.get('rig', {}).get('name', '?')} "
            f"({m.get('rig', {}).get('backend', '?')}), {len(rs.entries)} trials. Two-cursor "
            "sprint task on a 1-DOF knee exoskeleton with emulated inertia compensation "
            "(Aguirre-Ollinger et al.).")


def is_simulated(rs: RecordedSession) -> bool:
    return (rs.manifest.get("rig") or {}).get("backend") in SIMULATED_BACKENDS


def _subject(rs: RecordedSession, info: dict[str, str]) -> Subject:
    m = rs.manifest
    desc = info.get("description") or (
        f"simulated subject (exotrial.sim), seed {m.get('seed')}" if is_simulated(rs)
        else "human subject")
    return Subject(subject_id=rs.subject, species=info.get("species") or "Homo sapiens",
                   sex=info.get("sex") or "U", age=info.get("age") or DEFAULT_AGE,
                   description=desc)


def _device(m: dict) -> str:
    rig = m.get("rig") or {}
    came_up = m.get("rig_came_up") or {}
    return json.dumps({"backend": rig.get("backend"), "rig_file": m.get("rig_file"),
                       "drive_identity": came_up.get("drive_identity"), "eds": came_up.get("eds"),
                       "drive": rig.get("drive"), "sensors": rig.get("sensors"),
                       "can": rig.get("can")}, default=str)


def _notes(rs: RecordedSession, placed: list[PlacedTrial]) -> str:
    m = rs.manifest
    left_out = [f"{st.file}: {st.problem}" for st in rs.trials if st.trial is None]
    laid = [p.st.file for p in placed if p.start_from != "started_at"]
    return json.dumps({
        "protocol_file": m.get("protocol_file"), "protocol_sha256": m.get("protocol_sha256"),
        "software_version": m.get("software_version"), "software_commit":
        m.get("software_commit"), "exported_by": f"exotrial {__version__}",
        "session_values": m.get("values", {}), "seed": m.get("seed"),
        "trials_laid_end_to_end": laid, "left_out": left_out,
        "partial_files": rs.partial_files}, indent=1, default=str)


def _axis(placed: list[PlacedTrial]) -> np.ndarray:
    return np.concatenate([p.start_time + (p.trial.arrays["t"] - p.trial.arrays["t"][0])
                           for p in placed]) if placed else np.empty(0)


def _add_channels(nwb: NWBFile, placed: list[PlacedTrial]) -> None:
    if not placed:
        return
    first = placed[0].trial
    t = _axis(placed)
    dt = float(first.attrs.get("dt", 1e-3))
    regular = len(t) > 1 and bool(np.allclose(np.diff(t), dt, rtol=0, atol=1e-9))
    shared = None
    for name, unit in first.units.items():
        if name == "t":
            continue
        data = np.concatenate([p.trial.arrays[name] for p in placed])
        kw = ({"rate": 1.0 / dt, "starting_time": float(t[0])} if regular else
              {"timestamps": shared if shared is not None else H5DataIO(t, compression="gzip")})
        ts = TimeSeries(name=name, data=H5DataIO(data, compression="gzip", compression_opts=1,
                                                  shuffle=True),
                        unit=unit, description=f"{name} ({unit}), 1 kHz within each trial",
                        comments="the recording pauses between trials: see the trials table",
                        **kw)
        nwb.add_acquisition(ts)
        if not regular and shared is None:
            shared = ts


def _add_trials(nwb: NWBFile, rs: RecordedSession, placed: list[PlacedTrial]) -> None:
    if not placed:
        return
    for col, desc in TRIAL_COLUMNS.items():
        nwb.add_trial_column(name=col, description=desc)
    for p in placed:
        nwb.add_trial(start_time=p.start_time, stop_time=p.stop_time, **trial_row(p.st, p))


def _add_events(nwb: NWBFile, placed: list[PlacedTrial]) -> None:
    rows = sorted((e for p in placed for e in trial_events(p)), key=lambda e: e["time"])
    if not rows:
        return
    ev = TimeIntervals(name="events", description="I_c switches, faults, difficulty reports "
                       "and operator notes, each over the control period (1 ms) it happened in")
    ev.add_column(name="seq", description="the trial's position in the schedule")
    ev.add_column(name="what", description="I_c, fault, difficulty or operator_note")
    ev.add_column(name="value", description="the new I_c (kg m^2) for I_c; NaN otherwise")
    ev.add_column(name="text", description="the fault, report or note")
    for e in rows:
        ev.add_row(start_time=e["time"], stop_time=e["time"] + e["dt"], seq=e["seq"],
                   what=e["what"],
                   value=e["value"], text=e["text"])
    nwb.add_time_intervals(ev)


def _add_log(nwb: NWBFile, rs: RecordedSession, start) -> None:
    """The session log (session.log.jsonl): every event, command, fault, refusal and note,
    at its time on the session's clock (its wall time less the session's start)."""
    import datetime as _dt

    log = rs.log
    if log.empty:
        return
    table = TimeIntervals(name="session_log", description="the session log (exotrial's "
                          "session.log.jsonl): events, operator commands, faults, refusals, "
                          "notes, each at the moment it was logged")
    for col, desc in (("event", "what happened (trial_started, command, fault, note ...)"),
                      ("level", "INFO or WARNING"), ("trial", "the seq of the trial running "
                       "or next (-1: none)"), ("operator", "the operator id of the setup"),
                      ("source", "operator window or headless"),
                      ("message", "the line a person reads"), ("details", "the event's fields, "
                       "'name=value; ...'"),
                      ("logged_at", "its wall-clock moment, ISO 8601 with the zone (not a "
                       "_time column: NWB reads those as seconds)")):
        table.add_column(name=col, description=desc)
    for e in log.itertuples(index=False):
        t = max(0.0, (_dt.datetime.fromisoformat(e.time) - start).total_seconds())
        trial = -1 if e.trial is None or e.trial != e.trial else int(e.trial)
        table.add_row(start_time=t, stop_time=t + LOG_RESOLUTION_S, event=e.event,
                      level=e.level, trial=trial,
                      operator=e.operator or "", source=e.source or "", message=e.message,
                      details="; ".join(f"{k}={v}" for k, v in (e.data or {}).items()),
                      logged_at=e.time)
    nwb.add_time_intervals(table)


def write(rs: RecordedSession, out: Path, on_trial=None, meta: Metadata | None = None) -> Path:
    """Write ``<out>/sub-S_ses-X.nwb`` (via a temporary file; never half a file)."""
    rs.read_all(on_trial)
    placed = place(rs)
    path = Path(out) / f"{session_stem(rs)}.nwb"
    tmp = path.with_name(f".{path.stem}.writing.nwb")
    with NWBHDF5IO(tmp, "w") as io:
        io.write(build(rs, placed, meta))
    tmp.replace(path)
    return path
