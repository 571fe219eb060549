"""Per-trial measures (paper §2.3.3, eq. 9, eq. 14, §3.2, Table 1).

Omega_h, the cursors, e_x and t_c are re-computed from the recorded velocity with
:mod:`exotrial.taskmath` — the same definition the worker used live — and checked against the
recorded Omega_h. A measure a trial cannot yield is ``NaN`` with the reason in ``missing``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..storage import read_trial
from ..taskmath import cursors, omega_h, time_to_zero_error
from ..trips import Outcome
from .emg import EMG_COLUMNS, Envelopes, Pair, raw_columns, trial_envelopes
from .errorfit import fit_error_response
from .hilbert import swing_mode
from .work import WORK_COLUMNS, Body, trial_work

NAN = math.nan
COLUMNS = ("subject", "session", "seq", "condition", "trial", "catch", "dropped", "outcome",
           "I_c", "Omega_ref", "t_c", "Omega_h_tr", "f_c_tr", "A_c_tr", "rms_e_x_ss", "K_E",
           "zeta_E", "omega_nE", "alpha_E", "sigma_E", "Omega_h_ss", "Omega_h_ss_tc", "Omega_h_ic0",
           "Omega_h_max", "Omega_h_max_all", *WORK_COLUMNS, *EMG_COLUMNS,
           "missing")


@dataclass
class Trial:
    """One recorded trial, loaded for analysis."""

    subject: str
    session: str
    attrs: dict
    ch: dict[str, np.ndarray]
    path: Path
    row: dict = field(default_factory=dict)
    #: the arm's and the leg's models (the session's manifest): None, no muscle torque
    body: Body | None = None
    #: the other instruments' streams recorded with the trial (storage/streams.py)
    streams: dict = field(default_factory=dict)
    #: the rig file's flexor/extensor pair, and the protocol's EMG settings
    pair: Pair | None = None
    emg: dict = field(default_factory=dict)
    #: the pair's envelopes, once measured (analysis/emg.py normalises them per session)
    envelopes: Envelopes | None = None


def load(path: Path, subject: str, session: str) -> Trial:
    rec = read_trial(path)
    return Trial(subject, session, rec.attrs, rec.arrays, Path(path))


def transient_mean(t: np.ndarray, x: np.ndarray, t_c: float) -> float:
    """(1/t_c) ∫₀^t_c x dt, eq. (14) (trapezoidal)."""
    m = t <= t_c
    if np.count_nonzero(m) < 2 or t_c <= 0:
        return NAN
    return float(np.trapezoid(x[m], t[m]) / t_c)


def window_mean(t: np.ndarray, x: np.ndarray, t0: float, t1: float) -> float:
    """Time average of x over [t0, t1] (Table 1); NaN if the trial does not cover it."""
    m = (t >= t0) & (t <= t1)
    if np.count_nonzero(m) < 2 or t[-1] < t1 - 1e-6:
        return NAN
    return float(np.trapezoid(x[m], t[m]) / (t[m][-1] - t[m][0]))


#: the measures that need the swing's EMD, and the second-order error fit (the costly ones)
EMD_MEASURES = frozenset({"f_c_tr", "A_c_tr"})
FIT_MEASURES = frozenset({"K_E", "zeta_E", "omega_nE", "alpha_E", "sigma_E"})


def measure(tr: Trial, needs: frozenset[str] | None = None) -> dict:
    """Every per-trial measure of the paper for one trial, as a row of :data:`COLUMNS`.

    ``needs``: only these measures are computed (the others stay NaN, not reported missing):
    a study planner that tests t_c skips the EMD and the error fit."""
    a, ch = tr.attrs, tr.ch
    t, dt = ch["t"], float(a.get("dt", 1e-3))
    missing: list[str] = []
    row = {"subject": tr.subject, "session": tr.session, "seq": int(a["seq"]),
           "condition": a["condition"], "trial": int(a["index"]), "catch": a.get("catch", ""),
           "dropped": bool(a.get("dropped", False)), "outcome": a.get("outcome", ""),
           "I_c": float(np.min(ch["I_c"])) if len(t) else NAN,
           "Omega_ref": float(a.get("Omega_ref", NAN))}
    row.update({k: NAN for k in COLUMNS if k not in row and k != "missing"})
    if row["outcome"] != Outcome.COMPLETE:
        missing.append(f"trial {row['outcome'] or 'without outcome'}")
    Om = omega_h(ch["omega"], dt, float(a.get("rms_window_s", 1.0)))
    # the catch trials' peaks (#11 / #10): before 7.5 s, and over the whole trial (a sprint
    # often peaks after 7.5 s)
    row["Omega_h_max"] = float(np.max(Om[t < 7.5])) if np.any(t < 7.5) else NAN
    row["Omega_h_max_all"] = float(np.max(Om)) if len(Om) else NAN
    sprint = a.get("task") == "sprint" and row["Omega_ref"] > 0
    if sprint:
        _sprint_measures(row, t, Om, ch, missing, needs)
    if row["catch"] == "ic_off_window":
        row["Omega_h_ss"] = window_mean(t, Om, 7.5, 15.0)  # Table 1
        if math.isfinite(row["t_c"]) and row["t_c"] < 15.0:  # the steady state from t_c on
            row["Omega_h_ss_tc"] = window_mean(t, Om, row["t_c"], 15.0)
        row["Omega_h_ic0"] = window_mean(t, Om, 15.0, 22.5)
    if needs is None or needs & WORK_COLUMNS.keys():
        t_c = row["t_c"] if math.isfinite(row["t_c"]) else None
        row.update(trial_work(ch, dt, tr.body, t_c, bool(a.get("coupled", True))))
    if needs is None or needs & EMG_COLUMNS.keys():
        tr.envelopes = trial_envelopes(tr.streams, tr.pair, tr.emg)
        row.update(raw_columns(tr.envelopes))
    row["missing"] = "; ".join(missing)
    return row


def _sprint_measures(row: dict, t: np.ndarray, Om: np.ndarray, ch: dict,
                     missing: list[str], needs: frozenset[str] | None = None) -> None:
    dt = float(t[1] - t[0]) if len(t) > 1 else 1e-3
    _, _, _, e_x = cursors(Om, row["Omega_ref"], dt)
    t_c = time_to_zero_error(t, e_x)
    if t_c is None:
        missing.append("no zero crossing of e_x: t_c and transient means undefined")
    else:
        row["t_c"] = t_c
        row["Omega_h_tr"] = transient_mean(t, Om, t_c)
        ss = t > t_c
        row["rms_e_x_ss"] = float(np.sqrt(np.mean(e_x[ss] ** 2))) if ss.any() else NAN
        if needs is None or needs & EMD_MEASURES:
            _swing_measures(row, t, ch["theta"], dt, t_c, missing)
    if needs is not None and not needs & FIT_MEASURES:
        return
    fit = fit_error_response(t, e_x, row["Omega_ref"])
    if fit is None:
        missing.append("second-order error fit failed")
    else:
        row.update(K_E=fit.K_E, zeta_E=fit.zeta_E, omega_nE=fit.omega_nE, alpha_E=fit.alpha_E,
                   sigma_E=fit.sigma_E)


def _swing_measures(row: dict, t: np.ndarray, theta: np.ndarray, dt: float, t_c: float,
                    missing: list[str]) -> None:
    """f_c and A_c over the transient, eq. (14), from the swing's EMD mode (§2.3.3)."""
    mode = swing_mode(t, theta, 1.0 / dt, window=(0.0, t_c))
    if mode is None:
        missing.append("no swing oscillation found by EMD: f_c, A_c undefined")
    else:
        row["f_c_tr"] = transient_mean(mode.t, mode.f_c, t_c)
        row["A_c_tr"] = transient_mean(mode.t, mode.A_c, t_c)
