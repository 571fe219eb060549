"""A session on one time axis, and its trials table: what every export format writes the same way.

Times are seconds from the session's start (the manifest's ``created_at``). A trial run at the
real-time clock starts at its recorded wall-clock ``started_at``. A trial without a usable start
(simulated time, where the trial's own clock outruns the wall clock, or a file written before
``started_at`` was recorded) is laid after the previous one with the protocol's rest between; the
export says which trials were laid so (``start_from`` = ``"laid end to end"``).
"""

from __future__ import annotations

import datetime as _dt
import json
from dataclasses import dataclass

import numpy as np

from ..storage import RecordedSession, RecordedTrial, SessionTrial

#: the trials table's columns, in order, with their descriptions (NWB column descriptions)
TRIAL_COLUMNS: dict[str, str] = {
    "file": "the trial's HDF5 file in the session folder",
    "seq": "position in the protocol's schedule (0-based)",
    "block": "block index in the protocol (-1: the preferred-velocity trial)",
    "condition": "PREFERRED, UNCOUPLED, BASELINE, CALIBRATION or ASSIST",
    "trial_index": "trial number within its block (1-based)",
    "attempt": "run of this schedule position (a repeated trial is attempt 2, ...)",
    "catch": "catch-trial type ('' for none): ic_off or ic_off_window",
    "dropped": "the protocol drops this trial from the analysis (first of a block)",
    "status": "complete, aborted, incomplete, unreadable, missing or 'not in manifest'",
    "outcome": "the outcome recorded in the trial file",
    "started_at": "wall-clock start (ISO 8601), '' if not recorded",
    "start_from": "'started_at' or 'laid end to end' (how start_time was placed)",
    "planned_duration_s": "planned duration (s)",
    "actual_duration_s": "recorded duration (s)",
    "t_c": "time to zero cursor error, eq. (9) (s); NaN if none",
    "Omega_ref": "target RMS velocity Omega_ref (rad/s); 0 in free swing",
    "I_c_profile": "the I_c schedule as JSON [[t_start_s, I_c_kgm2], ...]",
    "I_c_min": "most negative I_c applied (kg m^2)",
    "period_median_s": "median control period (s)",
    "period_p99_s": "99th percentile control period (s)",
    "period_max_s": "longest control period (s)",
    "missed_deadlines": "control periods longer than 1.5 dt",
    "missed_samples": "samples lost between worker and session",
    "clock": "realtime or fast (simulated time)",
    "fault": "the fault that ended the trial ('' if none)",
    "stop_reason": "why the trial stopped early ('' if it ran out)",
    "difficulty_reported": "the subject reported difficulty (calibration)",
    "operator_notes": "the operator's notes on this trial",
}


@dataclass
class PlacedTrial:
    """A readable trial with its place on the session's time axis."""

    st: SessionTrial
    start_time: float
    stop_time: float
    start_from: str

    @property
    def trial(self) -> RecordedTrial:
        """Its recorded trial (a placed trial was readable: :func:`place` places no other)."""
        assert self.st.trial is not None, "only readable trials are placed"
        return self.st.trial


def session_start(manifest: dict) -> _dt.datetime:
    """The session's start, timezone-aware (old manifests: ``created`` in local time)."""
    if manifest.get("created_at"):
        return _dt.datetime.fromisoformat(manifest["created_at"])
    stamp = str(manifest.get("created", ""))[:15]
    try:
        return _dt.datetime.strptime(stamp, "%Y%m%d-%H%M%S").astimezone()
    except ValueError:
        return _dt.datetime.fromtimestamp(0).astimezone()


def rest_s(manifest: dict) -> float:
    return float(manifest.get("protocol", {}).get("task", {}).get("rest_s", 0.0) or 0.0)


def place(rs: RecordedSession) -> list[PlacedTrial]:
    """Every readable trial of the session on the session's time axis, strictly increasing."""
    t0, rest = session_start(rs.manifest), rest_s(rs.manifest)
    out: list[PlacedTrial] = []
    prev_stop = 0.0
    for st in rs.trials:
        if st.trial is None:
            continue
        a, t = st.trial.attrs, st.trial.arrays["t"]
        dt = float(a.get("dt", 1e-3))
        span = float(t[-1] - t[0]) + dt if len(t) else 0.0
        start, how = None, "laid end to end"
        if a.get("started_at") and a.get("clock") == "realtime":
            s = (_dt.datetime.fromisoformat(str(a["started_at"])) - t0).total_seconds()
            if s >= prev_stop:
                start, how = s, "started_at"
        if start is None:
            start = prev_stop + (rest if out else 0.0)
        out.append(PlacedTrial(st, start, start + span, how))
        prev_stop = start + span
    return out


def trial_row(st: SessionTrial, placed: PlacedTrial | None = None) -> dict:
    """One row of the trials table; a trial that could not be read keeps its manifest entry."""
    e = st.entry
    a = st.trial.attrs if st.trial is not None else {}
    g = {**e, **a}
    prof = np.asarray(a.get("I_c_profile", np.empty((0, 2))), dtype=float).reshape(-1, 2)
    ic = st.trial.arrays.get("I_c") if st.trial is not None else None
    row = {
        "file": st.file, "seq": int(g.get("seq", -1)), "block": int(g.get("block", -1)),
        "condition": str(g.get("condition", "")), "trial_index": int(g.get("index", -1)),
        "attempt": int(g.get("attempt", 1)), "catch": str(g.get("catch", "") or ""),
        "dropped": bool(g.get("dropped", False)), "status": st.status,
        "outcome": str(a.get("outcome", e.get("outcome", "")) or ""),
        "started_at": str(a.get("started_at", "") or ""),
        "start_from": placed.start_from if placed else "",
        "planned_duration_s": _f(a.get("planned_duration_s")),
        "actual_duration_s": _f(a.get("actual_duration_s")),
        "t_c": _f(a.get("t_c")), "Omega_ref": _f(a.get("Omega_ref")),
        "I_c_profile": json.dumps(prof.tolist()),
        "I_c_min": float(np.min(ic)) if ic is not None and len(ic) else float("nan"),
        "period_median_s": _f(a.get("period_median_s")), "period_p99_s": _f(a.get("period_p99_s")),
        "period_max_s": _f(a.get("period_max_s")),
        "missed_deadlines": int(a.get("missed_deadlines", 0) or 0),
        "missed_samples": int(a.get("missed_samples", 0) or 0),
        "clock": str(a.get("clock", "") or ""), "fault": str(a.get("fault", "") or ""),
        "stop_reason": str(a.get("stop_reason", "") or ""),
        "difficulty_reported": bool(a.get("difficulty_reported", False)),
        "operator_notes": str(a.get("operator_notes", "") or ""),
    }
    if st.problem:
        row["operator_notes"] = "; ".join(str(x) for x in (row["operator_notes"], st.problem)
                                           if x)
    return row


def _f(v) -> float:
    try:
        return float(v)
    except (TypeError, ValueError):
        return float("nan")


def trial_events(p: PlacedTrial) -> list[dict]:
    """The trial's events on the session's time axis: I_c switches and other worker events,
    then the fault, the difficulty report and the operator's notes at the trial's end."""
    rec = p.trial
    seq = int(rec.attrs.get("seq", -1))
    dt = float(rec.attrs.get("dt", 1e-3))
    t0 = float(rec.arrays["t"][0]) if len(rec.arrays["t"]) else 0.0
    out = [{"time": p.start_time + float(r.t) - t0, "dt": dt, "seq": seq, "what": str(r.what),
            "value": float(r.value), "text": ""} for r in rec.events.itertuples()]
    a, end = rec.attrs, p.stop_time
    for what, text in (("fault", a.get("fault")), ("difficulty", "subject reported difficulty"
                       if a.get("difficulty_reported") else ""),
                       ("operator_note", a.get("operator_notes"))):
        if text:
            out.append({"time": end - dt, "dt": dt, "seq": seq, "what": what, "value": float("nan"),
                        "text": str(text)})
    return out
