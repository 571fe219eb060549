"""Work and torque (analysis/work.py): known answers, and the inverse dynamics against the
simulated subject's own muscle torque, which the simulated rig records as its truth."""

import math

import numpy as np
import pytest

from exotrial.analysis import work as W  # noqa: N812 (the module as the equations name it)
from exotrial.storage import read_session


def _swing(seconds=6.0, dt=1e-3, hz=1.0, amp=0.6):
    t = np.arange(0, seconds, dt)
    w = 2 * np.pi * hz
    return t, amp * np.sin(w * t), amp * w * np.cos(w * t), -amp * w * w * np.sin(w * t)


def test_a_pure_inertia_does_no_negative_damping_work_and_a_lagging_one_does():
    dt = 1e-3
    t, th, om, acc = _swing(dt=dt)
    ic = np.full_like(t, -0.1)
    exact = {"t": t, "omega": om, "tau_ic": -ic * acc, "I_c": ic}
    w_ic, w_nd = W.negative_damping_work(exact)
    assert abs(w_nd) < 1e-3 and abs(w_ic) < 0.02  # an inertia stores and returns energy
    lag = 0.02  # a_f late by 20 ms: the filter's lag, a negative damping (Figure 4)
    late = np.interp(t - lag, t, acc)
    w_ic, w_nd = W.negative_damping_work({**exact, "tau_ic": -ic * late})
    # a(t - lag) ≈ a + lag·w²·ω on a sine: the extra power -I_c·lag·w²·ω² pushes the leg
    w2 = (2 * np.pi) ** 2
    expected = 0.1 * lag * w2 * np.trapezoid(om * om, t)  # -I_c = 0.1
    assert w_nd == pytest.approx(expected, rel=0.05) and w_nd > 0


def test_the_exoskeletons_work_has_the_sign_of_its_push():
    dt = 1e-3
    t, th, om, acc = _swing(dt=dt)
    ch = {"t": t, "theta": th, "omega": om, "tau_s": -0.5 * om,  # the drive pushes along ω
          "tau_ic": np.zeros_like(t), "I_c": np.zeros_like(t)}
    row = W.trial_work(ch, dt, None, t_c=2.0, coupled=True)
    assert row["W_exo"] > 0 and row["W_exo_neg"] == pytest.approx(0, abs=1e-6)
    assert row["W_exo_tr"] + row["W_exo_ss"] == pytest.approx(row["W_exo"], rel=1e-3)
    assert np.isnan(row["W_mus"])  # no body model, no muscles' torque
    assert all(np.isnan(v) for v in W.trial_work(ch, dt, None, 2.0, coupled=False).values())


@pytest.fixture(scope="module")
def simulated_session(tmp_path_factory):
    from exotrial.cli.run import main as run

    out = tmp_path_factory.mktemp("work")
    assert run(["--protocol", "demo", "--seed", "11", "--out", str(out), "--subject", "w1"]) == 0
    return read_session(next((out / "w1").iterdir()))


def test_inverse_dynamics_meets_its_stated_error_against_the_simulated_subject(
        simulated_session):
    body = W.Body.from_manifest(simulated_session.manifest)
    assert body is not None and body.brace_k == pytest.approx(400.0)
    checked = 0
    for st in simulated_session.trials:
        a = st.trial.arrays
        if not st.trial.attrs["coupled"]:
            continue
        dt = float(st.trial.attrs["dt"])
        est, truth = W.muscle_torque(a, body, dt), W.lowpass(a["tau_mus"], dt)
        err = np.sqrt(np.mean((est - truth) ** 2)) / np.sqrt(np.mean(truth ** 2))
        assert err <= W.STATED_TORQUE_ERROR, (st.entry["condition"], err)
        w_true = np.trapezoid(a["tau_mus"] * a["omega"], a["t"])
        w = W.trial_work(a, dt, body, None, True)["W_mus"]
        assert abs(w - w_true) <= W.STATED_WORK_ERROR_J + 0.03 * abs(w_true), (w, w_true)
        checked += 1
    assert checked >= 4


def test_a_rigid_brace_misses_the_leg_brace_mode(simulated_session):
    """Why the brace's give is in the model: without it the error is several times larger."""
    body = W.Body.from_manifest(simulated_session.manifest)
    rigid = W.Body(**{**body.__dict__, "brace_k": None})
    errs = []
    for st in simulated_session.trials:
        if st.trial.attrs["coupled"] and st.entry["condition"] != "CALIBRATION":
            a, dt = st.trial.arrays, float(st.trial.attrs["dt"])
            truth = W.lowpass(a["tau_mus"], dt)
            errs.append([np.sqrt(np.mean((W.muscle_torque(a, b, dt) - truth) ** 2))
                         for b in (body, rigid)])
    e = np.array(errs)
    assert np.median(e[:, 1] / e[:, 0]) > 2


# ---- the report's line of activation against negative-damping work (analysis/energetics.py) --
def _coupled_trials(subjects: dict[str, list[tuple[float, float]]]):
    """Complete BASELINE/ASSIST trials: per subject its (W_nd, act) pairs."""
    import pandas as pd

    rows = [{"subject": s, "condition": "ASSIST" if w > 0 else "BASELINE", "dropped": False,
             "outcome": "complete", "catch": None, "W_nd": w, "act": act}
            for s, pairs in subjects.items() for w, act in pairs]
    return pd.DataFrame(rows)


@pytest.mark.parametrize("subjects, says", [
    ({"a": [(0, .30), (20, .25), (22, .24)], "b": [(0, .28), (18, .26), (21, .22)]},
     ["over 2 subjects (t-test of the slopes against 0: p = ", "± ", "(s.e.m.)", "r = -"]),
    ({"a": [(0, .26), (21, .243), (22, .249)]},
     ["over 1 subject (no t-test: it needs 2 or more subjects", "r = -"]),
    ({"a": [(0, .26), (21, .24)]}, ["no subject has the 3 coupled trials"]),
    ({"a": [(0, math.nan), (21, math.nan), (22, math.nan)]}, ["no EMG was recorded"]),
], ids=["two subjects", "one subject", "too few trials", "no EMG"])
def test_the_report_line_says_what_it_can_and_never_nan(subjects, says):
    from exotrial.analysis.energetics import activation_vs_work, report_line

    line = report_line(activation_vs_work(_coupled_trials(subjects)))
    assert "nan" not in line.lower() and "\n" not in line, line
    for words in says:
        assert words in line, line
    if "over 1 subject" in line:
        assert "±" not in line  # one subject has no s.e.m.
