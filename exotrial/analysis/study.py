"""A study: every session under the given paths, measured trial by trial, and summarised."""

from __future__ import annotations

import contextlib
import json
import math
from collections.abc import Iterable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from ..storage import RecordedTrial, StorageError, find_sessions, read_session
from ..taskmath import cursors, omega_h
from ..trips import Outcome
from .emg import Pair, add_activation
from .hilbert import swing_mode
from .measures import COLUMNS, Trial, measure
from .stats import anova, catch_ratios, mean_sem, paired_differences, percentage_variations
from .work import Body

SERIES_RATE_HZ = 20.0  # time histories for Figures 9 and 11, averaged on a common grid
MEASURES = ("t_c", "Omega_h_tr", "f_c_tr", "A_c_tr", "rms_e_x_ss", "sigma_E", "alpha_E")

#: the paper's published values (§3), shown beside ours in the report
PAPER: dict[str, Any] = {
    "t_c": {"U,B": (41.7, 21.2), "U,A": (19.0, 15.3), "p_condition": 0.007, "p_trial": 0.508},
    "sigma_E": {"p_condition": 0.582},
    "alpha_E": {"p_condition": 0.044},
    "Omega_h_tr": {"p_condition": 0.0}, "f_c_tr": {"p_condition": 0.0},
    "A_c_tr": {"p_condition": 0.0}, "rms_e_x_ss": {"p_condition": 0.0},
    "catch": {"ic_off": (0.96, 0.02), "p": 0.034},
    "I_c": (-0.1417, 0.0133),
}


#: what the report lists per session from its log (session.log.jsonl)
INCIDENTS = ("fault", "refused", "worker_silent")


@dataclass
class Study:
    trials: pd.DataFrame
    sessions: list[dict]
    series: dict[str, dict[str, list[np.ndarray]]] = field(default_factory=dict)
    example: dict | None = None
    #: what was left out, and why: {"file": path, "problem": sentence} (damaged, unknown, empty)
    skipped: list[dict] = field(default_factory=list)


@dataclass
class SessionPart:
    """One session's share of a study: what :func:`analyse` merges, in session order."""

    session: dict | None
    rows: list[dict]
    series: dict
    example: dict | None
    skipped: list[dict]


def measure_session(folder: Path, on_row=None,
                    needs: frozenset[str] | None = None) -> SessionPart:
    """Every trial of one session folder measured (``on_row(row)`` after each). With
    ``needs`` (measures.measure) only those measures, and no time histories or example for
    the figures."""
    try:
        rs = read_session(folder)
    except StorageError as e:  # named, left out, reported; the rest goes on
        return SessionPart(None, [], {}, None, [{"file": str(Path(folder) / "session.json"),
                                                 "problem": str(e)}])
    if not rs.entries:
        return SessionPart(None, [], {}, None, [{"file": str(folder),
                                                 "problem": "no trials recorded"}])
    subject, sid = rs.subject, rs.folder.name
    models = SessionModels.from_manifest(rs.manifest)
    log = rs.log
    incidents = log[log.event.isin(INCIDENTS)]
    part = SessionPart({"subject": subject, "session": sid, "folder": str(rs.folder),
                        "values": rs.manifest.get("values", {}),
                        "incidents": [{"time": e.time, "event": e.event, "plan": e.plan,
                                       "operator": e.operator, "message": e.message}
                                      for e in incidents.itertuples(index=False)]},
                       [], {}, None, [])
    envs: list = []
    for st in rs.iter_trials():
        if st.trial is None:
            part.skipped.append({"file": str(rs.folder / st.file), "problem": st.problem})
            if on_row:
                on_row(None)
            continue
        tr = _trial(subject, sid, st.trial, models)
        row = measure(tr, needs)
        part.rows.append(row)
        envs.append(tr.envelopes)
        if needs is None:  # the figures' time histories and example
            _collect_series(part.series, tr, row)
            if part.example is None and row["condition"] == "ASSIST" and row["catch"] == \
                    "ic_off_window":
                part.example = _example(tr)
        if on_row:
            on_row(row)
    add_activation(part.rows, envs, models.emg)  # normalised per subject: after all trials
    return part


def measure_recorded(subject: str, session: str, trials: Iterable[RecordedTrial],
                     needs: frozenset[str] | None = None,
                     manifest: dict | None = None) -> list[dict]:
    """The rows of trials already read (a session kept in memory, storage/memory.py), as
    :func:`measure_session` measures a folder's."""
    models = SessionModels.from_manifest(manifest or {})
    done = [_trial(subject, session, rec, models) for rec in trials]
    rows = [measure(tr, needs) for tr in done]
    add_activation(rows, [tr.envelopes for tr in done], models.emg)
    return rows


@dataclass(frozen=True)
class SessionModels:
    """What a session's manifest gives the measures beyond the trials: the body's model, the
    EMG pair and the protocol's EMG settings."""

    body: Body | None
    pair: Pair | None
    emg: dict

    @classmethod
    def from_manifest(cls, manifest: dict) -> SessionModels:
        emg = ((manifest.get("protocol") or {}).get("analysis") or {}).get("emg") or {}
        return cls(Body.from_manifest(manifest), Pair.from_manifest(manifest), emg)


def _trial(subject: str, session: str, rec: RecordedTrial, models: SessionModels) -> Trial:
    return Trial(subject, session, rec.attrs, rec.arrays, rec.path, body=models.body,
                 streams=rec.streams, pair=models.pair, emg=models.emg)


def analyse(paths: list[str | Path], progress=None, jobs: int = 1) -> Study:
    """Measure every trial of every session; gather time histories for the figures.

    ``jobs`` > 1 measures sessions in that many processes; the result is the serial one
    (sessions are merged in order). ``progress(done, total, row)`` after each trial (in
    parallel: as each session's results arrive)."""
    folders = find_sessions(paths)
    total = _count_trials(folders)
    done = [0]

    def on_row(row) -> None:
        done[0] += 1
        if progress:
            progress(done[0], total, row or {})

    if jobs <= 1 or len(folders) < 2:
        parts = [measure_session(f, on_row) for f in folders]
    else:
        parts = _measure_parallel(folders, jobs, on_row)
    study = Study(pd.DataFrame([], columns=list(COLUMNS)), [], {}, None, [])
    rows = []
    for part in parts:
        if part.session is not None:
            study.sessions.append(part.session)
        rows += part.rows
        study.skipped += part.skipped
        for cond, by_name in part.series.items():
            for name, arrays in by_name.items():
                study.series.setdefault(cond, {}).setdefault(name, []).extend(arrays)
        if study.example is None:
            study.example = part.example
    study.trials = pd.DataFrame(rows, columns=list(COLUMNS))
    return study


def _count_trials(folders: list[Path]) -> int:
    n = 0
    for f in folders:
        with contextlib.suppress(OSError, ValueError, AttributeError):  # counted when read
            n += len(json.loads((Path(f) / "session.json").read_text()).get("trials", []))
    return n


def _pool_context():
    """Forked measuring processes start at once with the analysis already imported (spawned
    ones import emd, numba and scipy afresh: ~1.5 s each); forking is only safe from a
    process with one thread, so with more (a GUI, a progress thread) they are spawned."""
    import multiprocessing as mp
    import threading

    if "fork" in mp.get_all_start_methods() and threading.active_count() == 1:
        return mp.get_context("fork")
    return mp.get_context("spawn")


def _measure_parallel(folders: list[Path], jobs: int, on_row) -> list[SessionPart]:
    from concurrent.futures import ProcessPoolExecutor

    parts: list[SessionPart | None] = [None] * len(folders)
    with ProcessPoolExecutor(min(jobs, len(folders)), mp_context=_pool_context()) as ex:
        futures = {ex.submit(measure_session, f): i for i, f in enumerate(folders)}
        try:
            from concurrent.futures import as_completed

            for fut in as_completed(futures):
                part = fut.result()
                parts[futures[fut]] = part
                for row in part.rows:
                    on_row(row)
                for _ in part.skipped:
                    on_row(None)
        except BaseException:
            ex.shutdown(wait=True, cancel_futures=True)
            raise
    return [p for p in parts if p is not None]  # every future answered, or it raised


def _collect_series(series: dict, tr, row: dict) -> None:
    if row["condition"] not in ("UNCOUPLED", "BASELINE", "ASSIST") or row["dropped"]:
        return
    if row["outcome"] != Outcome.COMPLETE or row["catch"] == "ic_off" or not row["Omega_ref"] > 0:
        return
    ch, dt = tr.ch, float(tr.attrs.get("dt", 1e-3))
    t = ch["t"]
    grid = np.arange(0, 15.0, 1.0 / SERIES_RATE_HZ)
    if t[-1] < grid[-1]:
        return
    Om = omega_h(ch["omega"], dt, float(tr.attrs.get("rms_window_s", 1.0)))
    _, _, _, e_x = cursors(Om, row["Omega_ref"], dt)
    s = series.setdefault(row["condition"], {"Omega_h": [], "e_x": [], "f_c": [], "A_c": []})
    s["Omega_h"].append(np.interp(grid, t, Om))
    s["e_x"].append(np.interp(grid, t, e_x))
    mode = swing_mode(t[t <= 15.0], ch["theta"][t <= 15.0], 1.0 / dt)
    if mode is not None:
        s["f_c"].append(np.interp(grid, mode.t, mode.f_c))
        s["A_c"].append(np.interp(grid, mode.t, mode.A_c))


def _example(tr) -> dict:
    ch = tr.ch
    step = 10
    return {k: ch[k][::step] for k in ("t", "Omega_h", "e_x", "I_c", "x_ref", "x_h")} | {
        "Omega_ref": float(tr.attrs.get("Omega_ref", math.nan))}


def summary(study: Study) -> dict:
    """Every percentage variation (mean, s.e.m.), every p-value, catch ratios, calibrated I_c."""
    out: dict = {"n_subjects": int(study.trials["subject"].nunique()),
                 "n_trials": int(len(study.trials)), "measures": {}}
    for m in MEASURES:
        out["measures"][m] = {"percentage_variation": percentage_variations(study.trials, m),
                              "anova_p": anova(study.trials, m),
                              "paper": PAPER.get(m, {})}
    a = study.trials[study.trials["condition"] == "ASSIST"]
    out["alpha_E_by_condition"] = {
        c: mean_sem(study.trials[study.trials["condition"] == c]["alpha_E"])
        for c in ("UNCOUPLED", "BASELINE", "ASSIST")}
    out["alpha_E_paired"] = paired_differences(study.trials, "alpha_E")
    out["catch"] = catch_ratios(study.trials) | {"paper": PAPER["catch"]}
    out["catch"]["p_ic_off_window"] = _catch_p(a, "Omega_h_ss")
    out["catch"]["p_ic_off_window_tc"] = _catch_p(a, "Omega_h_ss_tc")
    ics = {s["subject"]: s["values"].get("I_c_calibrated", {}).get("value")
           for s in study.sessions}
    out["I_c_calibrated"] = {"per_subject": ics, **mean_sem(pd.Series(
        [v for v in ics.values() if v is not None], dtype=float)), "paper": PAPER["I_c"]}
    from .coverage import left_out
    from .grading import grade, score

    grades = grade(out)
    out["grading"] = {"score": score(grades, out["n_subjects"]),
                      "rows": [g.as_dict() for g in grades]}
    from .energetics import activation_vs_work, work_by_condition

    out["work"] = work_by_condition(study.trials)
    out["activation_vs_work"] = activation_vs_work(study.trials)
    out["left_out"] = left_out(study.trials, MEASURES)
    out["skipped"] = list(study.skipped)
    out["incidents"] = {f"{s['subject']}/{s['session']}": s.get("incidents", [])
                        for s in study.sessions}
    out["missing"] = {str(k): int(v) for k, v in
                      study.trials["missing"].replace("", np.nan).dropna().value_counts().items()}
    return out


def _catch_p(assist: pd.DataFrame, steady: str) -> float:
    """Paired effect of removing I_c (#4, #8): Ω_h over [15, 22.5] s against the steady state,
    paired t-test over subjects (each subject's mean of its catch trials: n = subjects)."""
    from scipy import stats

    w = assist[assist["catch"] == "ic_off_window"]
    if steady not in w:
        return math.nan
    m = w.groupby("subject")[[steady, "Omega_h_ic0"]].mean().dropna()
    if len(m) < 2:
        return math.nan
    return float(stats.ttest_rel(m["Omega_h_ic0"], m[steady]).pvalue)


def write_tables(study: Study, out: Path) -> dict:
    out.mkdir(parents=True, exist_ok=True)
    study.trials.to_csv(out / "trials.csv", index=False)
    summ = summary(study)
    (out / "summary.json").write_text(json.dumps(json_safe(summ), indent=2, allow_nan=False))
    return summ


def json_safe(x):
    """JSON-safe: NaN/inf -> null (a missing value, never a made-up number)."""
    if isinstance(x, dict):
        return {str(k): json_safe(v) for k, v in x.items()}
    if isinstance(x, list | tuple):
        return [json_safe(v) for v in x]
    if isinstance(x, np.generic):
        x = x.item()
    if isinstance(x, float) and not math.isfinite(x):
        return None
    return x
