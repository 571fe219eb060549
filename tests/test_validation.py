"""Simulated study over 6 seeds: the paper's directions of effect (issue 3's list).

Numbers beside the paper's are printed (run with -s) and quoted in the issue notes. The
analysis is the one `exotrial-analyze` runs; nothing here is tuned to the answer.
"""

import json

import pytest

from exotrial.cli.analyze import main as analyze
from exotrial.cli.run import main as run
from tests.conftest import ROOT

PROTOCOL = """\
name: validation
version: "1"
task: {rest_s: 0, countdown_s: 0}
preferred_velocity: {duration_s: 20, discard_initial_s: 5}
blocks:
  - {kind: uncoupled, trials: 3}
  - {kind: baseline, trials: 3}
  - {kind: calibration}
  - kind: assist
    trials: 6
    catch:
      - {type: ic_off_window, trial: 3}
      - {type: ic_off, trial: 6}
"""


@pytest.fixture(scope="module")
def summary(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("validation")
    p = tmp / "validation.yaml"
    p.write_text(PROTOCOL)
    assert run(["--subjects", "6", "--protocol", str(p), "--rig", str(ROOT / "rigs/sim.yaml"),
                "--out", str(tmp / "study")]) == 0
    assert analyze([str(tmp / "study"), "--out", str(tmp / "ana")]) == 0
    return json.loads((tmp / "ana" / "summary.json").read_text())


def test_baseline_slows_the_catch_up(summary):
    tc = summary["measures"]["t_c"]["percentage_variation"]
    print("R(t_c):", {k: (round(v["mean"], 1), round(v["sem"], 1)) for k, v in tc.items()},
          "paper U,B +41.7 ± 21.2, U,A +19.0 ± 15.3")
    assert tc["U,B"]["mean"] > 15 and tc["U,B"]["n"] == 6
    assert tc["B,A"]["mean"] < 0  # inertia compensation recovers the catch-up time ...
    assert tc["U,A"]["mean"] > 0  # ... but not down to UNCOUPLED: BASELINE > ASSIST > UNCOUPLED
    # significant; the paper's p (0.007) lies between the 5th and 95th percentiles of the
    # population's 6-subject studies (docs/simulation.md, "The population's spread")
    assert summary["measures"]["t_c"]["anova_p"]["condition"] < 0.05


def test_baseline_swings_slower(summary):
    fc = summary["measures"]["f_c_tr"]["percentage_variation"]
    print("R(f_c_tr):", {k: round(v["mean"], 1) for k, v in fc.items()})
    assert fc["U,B"]["mean"] < 0
    assert fc["B,A"]["mean"] > 0  # recovering in ASSIST


def test_calibration_lands_in_the_papers_region(summary):
    ic = summary["I_c_calibrated"]
    print("calibrated I_c:", ic["per_subject"])
    assert all(-0.2 <= v <= -0.09 for v in ic["per_subject"].values())


def test_removing_ic_slows_and_assist_tracks_worst(summary):
    a = summary["alpha_E_by_condition"]
    catch = summary["catch"]
    print("alpha_E:", {k: round(v["mean"], 3) for k, v in a.items()},
          "catch #11/#10:", catch["ic_off"], "#4,#8:", catch["ic_off_window"])
    assert catch["ic_off"]["mean"] < 1.0  # #11 / #10 (paper 0.96)
    assert catch["ic_off_window"]["mean"] < 1.0  # #4, #8: Ω_h with I_c = 0 / steady state
    rms = summary["measures"]["rms_e_x_ss"]["percentage_variation"]
    assert rms["U,A"]["mean"] > rms["U,B"]["mean"] > 0  # §3.2: highest in ASSIST


def test_the_study_meets_the_papers_targets(summary):
    """Every target of issue 15, here (the default seeds on this shorter protocol). On the
    paper's protocol each of 14 six-subject seed sets met 11-13 of the 13 (README's simulation
    notes). Nearest their edges here: #11 / #10 0.913 (target ≥ 0.90) and #4, #8 over
    [7.5, 15] s 0.984 (< 1)."""
    rows = {r["measure"]: r for r in summary["grading"]["rows"]}
    for r in rows.values():
        print(f"{'inside' if r['inside'] else 'OUTSIDE'}  {r['measure']}: {r['ours']} "
              f"(target {r['target']})")
    assert len(rows) == 13
    missed = {m: r["ours"] for m, r in rows.items() if not r["inside"]}
    assert not missed, missed
