"""Analysis: EMD/Hilbert, eq. 14, the error-response fit, eqs. 11-13, ANOVA, end to end."""

import json
import math

import numpy as np
import pandas as pd
import pytest

from exotrial.analysis.errorfit import fit_error_response, model_error, model_error_jacobian
from exotrial.analysis.hilbert import swing_mode
from exotrial.analysis.measures import transient_mean, window_mean
from exotrial.analysis.stats import anova, catch_ratios, percentage_variations, subject_means


def test_emd_hilbert_recovers_am_fm():
    fs = 1000.0
    t = np.arange(0, 15, 1 / fs)
    f_true = 0.9 + 0.2 * np.sin(2 * np.pi * t / 15)  # FM, Hz
    A_true = 0.5 + 0.2 * (t / 15)  # AM, rad
    phase = 2 * np.pi * np.cumsum(f_true) / fs
    theta = A_true * np.sin(phase) + 0.02 * np.sin(2 * np.pi * 8 * t)  # plus a fast mode
    mode = swing_mode(t, theta, fs)
    inner = (mode.t > 1) & (mode.t < 14)  # away from the ends: 1 s (about one cycle)
    f_at = np.interp(mode.t, t, f_true)
    A_at = np.interp(mode.t, t, A_true)
    assert np.max(np.abs(mode.f_c[inner] - f_at[inner])) <= 0.05
    assert np.max(np.abs(mode.A_c[inner] / A_at[inner] - 1)) <= 0.05


def test_no_oscillation_is_none():
    t = np.arange(0, 5, 1e-3)
    assert swing_mode(t, np.zeros_like(t), 1000.0) is None


def test_transient_and_window_means_known_answers():
    t = np.arange(0, 10, 1e-3)
    x = 2 * t  # mean over [0, t_c] is t_c
    assert transient_mean(t, x, 4.0) == pytest.approx(4.0, abs=1e-3)
    assert window_mean(t, x, 2.0, 6.0) == pytest.approx(8.0, abs=1e-3)
    assert math.isnan(window_mean(t, x, 7.5, 22.5))  # trial does not cover the window
    assert math.isnan(transient_mean(t, x, 0.0))


@pytest.mark.parametrize("params", [(1.0, 0.6, 1.5, 0.0), (1.2, 0.9, 2.0, -0.4),
                                    (0.8, 0.4, 1.0, 0.3)])
def test_error_fit_recovers_known_parameters(params):
    rng = np.random.default_rng(4)
    t = np.arange(0, 15, 1e-3)
    e = model_error(t, 2.0, *params) + 0.01 * rng.standard_normal(t.size)
    fit = fit_error_response(t, e, 2.0)
    for got, want in zip((fit.K_E, fit.zeta_E, fit.omega_nE, fit.alpha_E), params, strict=True):
        assert got == pytest.approx(want, abs=0.05 + 0.05 * abs(want))
    assert fit.sigma_E == pytest.approx(params[1] * params[2], rel=0.08)


@pytest.mark.parametrize("params", [(1.2, 0.5, 1.3, 0.4), (0.8, 1.6, 0.9, -0.3),
                                    (1.0, 1.00005, 2.0, 0.2), (2.0, 0.2, 3.0, 1.5)],
                         ids=["under", "over", "near-repeated-pole", "fast"])
def test_error_model_jacobian_equals_finite_differences(params):
    t = np.arange(0, 15, 0.02)
    J = model_error_jacobian(t, 2.4, *params)
    for i in range(4):
        h = 1e-6 * max(1.0, abs(params[i]))
        up, down = list(params), list(params)
        up[i] += h
        down[i] -= h
        fd = (model_error(t, 2.4, *up) - model_error(t, 2.4, *down)) / (2 * h)
        np.testing.assert_allclose(J[:, i], fd, rtol=0, atol=1e-6 * np.abs(fd).max())


def _table():
    rows = []
    # two subjects, hand-made: means (dropping trial 1) U=10/20, B=15/22, A=12/21
    data = {"s1": {"UNCOUPLED": [99, 9, 11], "BASELINE": [99, 14, 16], "ASSIST": [99, 12, 12]},
            "s2": {"UNCOUPLED": [99, 20, 20], "BASELINE": [99, 21, 23], "ASSIST": [99, 20, 22]}}
    for s, conds in data.items():
        for c, vals in conds.items():
            for i, v in enumerate(vals, 1):
                rows.append({"subject": s, "condition": c, "trial": i, "dropped": i == 1,
                             "outcome": "complete", "catch": "", "t_c": float(v)})
    return pd.DataFrame(rows)


def test_eq11_to_13_by_hand():
    df = _table()
    means = subject_means(df, "t_c")
    assert means.loc["s1", "UNCOUPLED"] == 10 and means.loc["s2", "BASELINE"] == 22
    pv = percentage_variations(df, "t_c")
    r1, r2 = 50.0, 10.0  # (15-10)/10, (22-20)/20
    assert pv["U,B"]["mean"] == pytest.approx((r1 + r2) / 2)
    assert pv["U,B"]["sem"] == pytest.approx(np.std([r1, r2], ddof=1) / math.sqrt(2))
    assert pv["B,A"]["per_subject"]["s1"] == pytest.approx((12 - 15) / 15 * 100)
    assert pv["U,A"]["n"] == 2


def test_anova_detects_a_condition_effect_and_not_a_null_one():
    rng = np.random.default_rng(0)
    rows = []
    for s in range(6):
        for c, shift in (("UNCOUPLED", 0.0), ("BASELINE", 1.5), ("ASSIST", 0.7)):
            for i in range(1, 6):
                rows.append({"subject": f"s{s}", "condition": c, "trial": i, "dropped": i == 1,
                             "outcome": "complete", "catch": "",
                             "t_c": 3 + shift + 0.3 * s + 0.2 * rng.standard_normal(),
                             "noise": rng.standard_normal()})
    df = pd.DataFrame(rows)
    assert anova(df, "t_c")["condition"] < 1e-6
    assert anova(df, "noise")["condition"] > 0.01


def test_catch_ratios():
    df = pd.DataFrame([
        {"subject": "a", "condition": "ASSIST", "trial": 4, "catch": "ic_off_window",
         "Omega_h_ss": 2.0, "Omega_h_ic0": 1.8, "Omega_h_max": 3.0},
        {"subject": "a", "condition": "ASSIST", "trial": 10, "catch": "", "Omega_h_ss": np.nan,
         "Omega_h_ic0": np.nan, "Omega_h_max": 3.0},
        {"subject": "a", "condition": "ASSIST", "trial": 11, "catch": "ic_off",
         "Omega_h_ss": np.nan, "Omega_h_ic0": np.nan, "Omega_h_max": 2.7}])
    c = catch_ratios(df)
    assert c["ic_off_window"]["mean"] == pytest.approx(0.9)
    assert c["ic_off"]["mean"] == pytest.approx(0.9)


def test_catch_ratios_average_each_subject_first_over_two_windows():
    rows = []
    for subj, trials in {"a": [(4, 0.8, 0.9), (8, 1.0, 1.0)], "b": [(4, 0.5, 0.6)]}.items():
        for trial, r, r_tc in trials:  # Ω_h(I_c=0) / steady state, for [7.5, 15] and [t_c, 15]
            rows.append({"subject": subj, "condition": "ASSIST", "trial": trial,
                         "catch": "ic_off_window", "Omega_h_ss": 2.0, "Omega_h_ss_tc": 2.0,
                         "Omega_h_ic0": 2.0 * r, "Omega_h_max": 3.0, "Omega_h_max_all": 3.0})
            rows[-1]["Omega_h_ss_tc"] = 2.0 * r / r_tc
        rows += [{"subject": subj, "condition": "ASSIST", "trial": 10, "catch": "",
                  "Omega_h_max": 3.0, "Omega_h_max_all": 4.0},
                 {"subject": subj, "condition": "ASSIST", "trial": 11, "catch": "ic_off",
                  "Omega_h_max": 2.7 if subj == "a" else 3.0, "Omega_h_max_all": 3.6}]
    c = catch_ratios(pd.DataFrame(rows))
    assert c["ic_off_window"]["mean"] == pytest.approx((0.9 + 0.5) / 2)  # not (0.8+1+0.5)/3
    assert c["ic_off_window"]["n"] == 2 and c["ic_off_window"]["per_subject"]["a"] == 0.9
    assert c["ic_off_window_tc"]["mean"] == pytest.approx((0.95 + 0.6) / 2)
    assert c["ic_off"]["mean"] == pytest.approx((0.9 + 1.0) / 2)
    assert c["ic_off_whole"]["mean"] == pytest.approx(0.9)
    assert set(c["windows"]) == {"ic_off_window", "ic_off_window_tc", "ic_off", "ic_off_whole"}


def test_alpha_E_compared_by_per_subject_differences():
    from exotrial.analysis.stats import paired_differences

    rows = []
    for subj, (b, a) in {"s1": (0.01, -0.30), "s2": (-0.02, -0.10), "s3": (0.001, -0.2)}.items():
        for cond, v in (("UNCOUPLED", 0.0), ("BASELINE", b), ("ASSIST", a)):
            for trial, dv in ((1, 9.0), (2, -0.01), (3, 0.01)):  # trial 1: adaptation, dropped
                rows.append({"subject": subj, "condition": cond, "trial": trial,
                             "dropped": trial == 1, "outcome": "complete", "catch": "",
                             "alpha_E": v + dv})
    d = paired_differences(pd.DataFrame(rows), "alpha_E")
    assert d["B,A"]["per_subject"]["s1"] == pytest.approx(-0.31)
    assert d["B,A"]["mean"] == pytest.approx((-0.31 - 0.08 - 0.201) / 3)
    assert d["B,A"]["n"] == 3 and d["by_condition"]["ASSIST"]["mean"] == pytest.approx(-0.2)
    # eq. (12)'s ratio would divide by BASELINE's near-zero means: -3100 %, +400 %, -20100 %


def test_grading_against_the_paper():
    from exotrial.analysis.grading import grade, score, table

    def pv(ub, ua, ba, n=6, sem=8.0):
        return {"U,B": {"mean": ub, "sem": sem, "n": n}, "U,A": {"mean": ua, "sem": sem, "n": n},
                "B,A": {"mean": ba, "sem": sem, "n": n}}

    summary = {"measures": {"t_c": {"percentage_variation": pv(40.0, 10.0, -20.0)},
                            "f_c_tr": {"percentage_variation": pv(-15.0, 1.0, 17.0)},
                            "rms_e_x_ss": {"percentage_variation": pv(60.0, 150.0, 40.0)},
                            "alpha_E": {"percentage_variation": pv(1.0, 2.0, -5.0)}},
               # alpha_E is graded on per-subject differences, not the ratio of eq. (12): a
               # positive zero in ASSIST (subjects behind in steady state) misses the target
               "alpha_E_paired": {"B,A": {"mean": 0.05, "sem": 0.02, "n": 6},
                                  "by_condition": {"ASSIST": {"mean": 0.08},
                                                   "BASELINE": {"mean": 0.03}}},
               "I_c_calibrated": {"mean": -0.14, "per_subject": {
                   "s1": -0.12, "s2": -0.13, "s3": -0.14, "s4": -0.15, "s5": -0.15, "s6": -0.18}},
               "catch": {"ic_off_whole": {"mean": 0.95, "sem": 0.01, "n": 6},
                         "ic_off_window": {"mean": 0.97, "sem": 0.01, "n": 6},
                         "ic_off_window_tc": {"mean": float("nan"), "n": 0}}}
    g = {r.measure: r.inside for r in grade(summary)}
    assert g["t_c, BASELINE vs UNCOUPLED (%)"] is True
    assert g["t_c, BASELINE vs UNCOUPLED: between-subject s.d. (pp)"] is True  # 8 × √6 = 19.6
    assert g["calibrated I_c: subjects within -0.16 to -0.11 (kg m²)"] is True  # 5 of 6
    assert g["alpha_E, ASSIST − BASELINE (1/s, per-subject means)"] is False
    summary["alpha_E_paired"]["B,A"]["mean"] = -0.2  # the paper's right-plane zero
    assert {r.measure: r.inside for r in grade(summary)}[
        "alpha_E, ASSIST − BASELINE (1/s, per-subject means)"] is True
    summary["alpha_E_paired"]["B,A"]["mean"] = 0.05
    assert g["#4, #8: Ω_h(I_c = 0) / steady state [t_c, 15] s"] is None  # not computable
    assert score(grade(summary)) == "11 of 13 targets inside (1 not computable)"
    lines = table([r.as_dict() for r in grade(summary)]).splitlines()
    assert len(lines) == 13
    assert lines[0].split()[0] == "inside" and "(target +20.5 to +62.9)" in lines[0]
    assert [ln.split()[0] for ln in lines].count("OUTSIDE") == 1  # alpha_E
    assert lines[8].split()[0] == "n/a" and "#4, #8" in lines[8]


def test_end_to_end_study(tmp_path):
    from exotrial.cli.analyze import main as analyze
    from exotrial.cli.run import main as run
    from tests.conftest import DEMO_PROTOCOL, ROOT

    study = tmp_path / "study"
    assert run(["--subjects", "2", "--protocol", str(DEMO_PROTOCOL), "--rig",
                str(ROOT / "rigs/sim.yaml"), "--out", str(study)]) == 0
    out = tmp_path / "ana"
    assert analyze([str(study), "--out", str(out)]) == 0
    trials = pd.read_csv(out / "trials.csv", keep_default_na=False)
    for col in ("subject", "condition", "trial", "catch", "dropped", "t_c", "Omega_h_tr",
                "f_c_tr", "A_c_tr", "rms_e_x_ss", "alpha_E", "sigma_E"):
        assert col in trials.columns
    assert set(trials["condition"]) == {"PREFERRED", "UNCOUPLED", "BASELINE", "CALIBRATION",
                                        "ASSIST"}
    summary = json.loads((out / "summary.json").read_text())
    assert summary["n_subjects"] == 2
    assert summary["grading"]["rows"] and "targets inside" in summary["grading"]["score"]
    assert summary["measures"]["t_c"]["percentage_variation"]["U,B"]["mean"] > 0
    html = (out / "report.html").read_text()
    assert "data:image/png;base64" in html and "paper" in html
    for name in ("fig04_impedance", "fig08_t_c", "fig09_kinematics", "fig11_e_x"):
        assert (out / f"{name}.png").stat().st_size > 5000 and (out / f"{name}.svg").exists()
    free = trials[trials["condition"] == "PREFERRED"]
    assert free["missing"].iloc[0] == "" or free["t_c"].iloc[0] == ""


def test_analyze_bad_input(tmp_path, capsys):
    from exotrial.cli.analyze import main as analyze

    assert analyze([str(tmp_path / "nope"), "--out", str(tmp_path / "o")]) == 1
    assert "no such file" in capsys.readouterr().err


def test_analyze_impedance_draws_figure4_and_reports_the_stability_boundary(tmp_path, capsys):
    from exotrial.cli.analyze import main as analyze
    from exotrial.control.params import LegParams
    from exotrial.control.stability import coupled_poles, most_negative_stable_ic

    assert analyze(["impedance", "--out", str(tmp_path)]) == 0
    assert (tmp_path / "fig04_impedance.png").stat().st_size > 5000
    boundary = most_negative_stable_ic(LegParams())
    assert f"stable down to I_c = {boundary:.3f}" in capsys.readouterr().out
    assert max(coupled_poles(boundary + 0.005, LegParams()).real) < 0
    assert max(coupled_poles(boundary - 0.005, LegParams()).real) > 0
    heavier = LegParams(I_h=0.44, b_h=0.4)  # more damping: stable further
    assert most_negative_stable_ic(heavier) < boundary


def test_damaged_data_is_named_left_out_and_reported(tmp_path):
    """A truncated trial file, a session.json of an unknown format version, a session with no
    trials: each is named with its problem, left out, and reported; the rest is analysed."""
    import json
    import shutil
    import subprocess
    import sys

    from exotrial.session.setup import new_session
    from tests.conftest import DEMO_PROTOCOL, ROOT

    data = tmp_path / "D"
    r = new_session(DEMO_PROTOCOL, ROOT / "rigs/sim.yaml", "ok1", data, 1)
    r.run_all()
    good = r.s.store.folder
    bad = data / "bad1" / "s"
    shutil.copytree(good, bad)
    victim = sorted(bad.glob("trial-*.h5"))[2]
    victim.write_bytes(victim.read_bytes()[:5000])  # truncated
    newer = data / "new1" / "s"
    shutil.copytree(good, newer)
    m = json.loads((newer / "session.json").read_text())
    (newer / "session.json").write_text(json.dumps({**m, "format": "exotrial-session/9"}))
    empty = new_session(DEMO_PROTOCOL, ROOT / "rigs/sim.yaml", "empty1", data, 1)
    empty.close()
    out = subprocess.run([sys.executable, "-m", "exotrial.cli.analyze", str(data), "--out",
                          str(tmp_path / "A")], capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr
    assert "Traceback" not in out.stderr
    assert f"left out {victim}" in out.stderr and "truncated" in out.stderr
    assert "session format 'exotrial-session/9'" in out.stderr
    assert "no trials recorded" in out.stderr
    summary = json.loads((tmp_path / "A" / "summary.json").read_text())
    assert {s["file"] for s in summary["skipped"]} == {
        str(victim), str(newer / "session.json"), str(empty.s.store.folder)}
    assert summary["n_trials"] == 7 + 6  # the good session, and the rest of the damaged one
    assert str(victim) in (tmp_path / "A" / "report.html").read_text()


def test_the_report_lists_each_sessions_faults_and_refusals_from_its_log(tmp_path):
    import json

    import pytest

    from exotrial.cli.analyze import main
    from exotrial.session.runner import ActionRefused
    from exotrial.session.setup import new_session
    from tests.conftest import DEMO_PROTOCOL, ROOT

    r = new_session(DEMO_PROTOCOL, ROOT / "rigs/sim.yaml", "inc1", tmp_path / "D", 1,
                    operator="op3")
    r.worker_config.inject = {"sensor_fault": "full_scale", "sensor_at_s": 1.0}
    with pytest.raises(ActionRefused):
        r.run_all()  # PREFERRED faults three times: the session stops
    assert main([str(tmp_path / "D"), "--out", str(tmp_path / "A")]) == 0
    summary = json.loads((tmp_path / "A" / "summary.json").read_text())
    (rows,) = summary["incidents"].values()
    faults = [x for x in rows if x["event"] == "fault"]
    assert len(faults) == 3 and all(x["plan"] == "PREFERRED #1" for x in faults)
    assert all("sensor value out of range" in x["message"] and x["operator"] == "op3"
               for x in faults)
    html = (tmp_path / "A" / "report.html").read_text()
    assert "Faults and refusals, per session" in html and html.count("sensor value out") == 3


def test_a_subject_who_never_catches_the_target_is_named_and_the_ns_say_so(tmp_path):
    """Issue 31: one of three subjects made to miss the target in every sprint trial (t_c
    undefined, as a weak simulated subject's are): every graded line shows the subjects it
    stands on, the headline says "on 2 of 3 subjects", and the subject is named with why, in
    summary.json's left_out, the terminal table and report.html."""
    from exotrial.analysis import grading
    from exotrial.analysis.report import write_report
    from exotrial.analysis.study import analyse, summary
    from exotrial.cli.run import main as run
    from tests.conftest import DEMO_PROTOCOL, ROOT

    study_dir = tmp_path / "study"
    assert run(["--subjects", "3", "--protocol", str(DEMO_PROTOCOL), "--rig",
                str(ROOT / "rigs/sim.yaml"), "--out", str(study_dir)]) == 0
    study = analyse([study_dir])
    t = study.trials
    weak = (t["subject"] == "sim02") & t["condition"].isin(["UNCOUPLED", "BASELINE", "ASSIST"])
    t.loc[weak, "t_c"] = np.nan
    t.loc[weak, "missing"] = "no zero crossing of e_x: t_c and transient means undefined"
    s = summary(study)
    assert s["measures"]["t_c"]["percentage_variation"]["U,B"]["n"] == 2
    (lost,) = [x for x in s["left_out"] if x["measure"] == "t_c"]
    sprints = int(weak.sum() - (t[weak]["dropped"].astype(bool)
                                | (t[weak]["outcome"] != "complete")
                                | (t[weak]["catch"] == "ic_off")).sum())
    assert lost["subject"] == "sim02" and lost["left_out"] and lost["trials_without"] == sprints
    assert lost["text"].startswith(f"sim02: target not caught in {sprints} of {sprints} "
                                   "sprint trials: left out of t_c")
    assert s["grading"]["score"].endswith(", on 2 of 3 subjects")
    rows = {r["measure"]: r for r in s["grading"]["rows"]}
    assert rows["t_c, BASELINE vs UNCOUPLED (%)"]["n"] == 2
    assert rows["calibrated I_c: mean (kg m²)"]["n"] == 3
    text = grading.table(s["grading"]["rows"])
    assert "t_c, BASELINE vs UNCOUPLED (%)" in text and "n = 2 subjects" in text
    out = tmp_path / "A"
    out.mkdir()
    html = write_report(s, [], out).read_text()
    assert "on 2 of 3 subjects" in html and lost["text"] in html and "(n=2, p=" in html
