"""The simulated subject: how it sprints and tracks, what it learns, how it stiffens and when it
reports difficulty: all from what it feels and sees."""

import math
from dataclasses import replace

import numpy as np
import pytest

from exotrial.control.controller import Controller
from exotrial.control.params import ControllerParams, DriveModel
from exotrial.device.fast_trial import FastTrial
from exotrial.device.safety import Safety, SafetyLimits
from exotrial.device.trial import CH, TrialLoop, TrialSpec
from exotrial.sim import population
from exotrial.sim.rig import SimRig
from exotrial.sim.subject import DRIVE_PER_DAMPING, Subject
from exotrial.sim.truth import PlantTruth


def _free_swing(rig: SimRig, profile: tuple, seconds: float) -> list[float]:
    """A free-swing (calibration-like) trial; the subject's co-contraction once a second."""
    ctl = Controller(DriveModel(), ControllerParams())
    loop = TrialLoop(TrialSpec(seconds, True, False, profile, 0.0, 1.0), rig, ctl,
                     Safety(SafetyLimits(), 1e-3), 1e-3)
    levels = []
    while not loop.done:
        loop.tick()
        if loop.k % 1000 == 0:
            levels.append(rig.subject.cocontraction)
    assert loop.safety.tripped is None
    return levels


def test_no_cocontraction_or_difficulty_in_baseline():
    rig = SimRig(PlantTruth(), population.draw(2), 1e-3, 2)
    levels = _free_swing(rig, ((0.0, 0.0),), 15.0)
    assert max(levels) < 0.05
    assert not rig.difficulty


def test_negative_damping_makes_the_subject_stiffen_and_relax_as_it_relearns():
    # a person who restores 90 % of the damping it feels lost (the population's range is
    # wider: issue 41), so that the rise is seen second by second
    rig = SimRig(PlantTruth(), replace(population.draw(2), cc_share=0.9), 1e-3, 2)
    # 15 s at a strong compensation, then I_c removed without the subject being told
    levels = _free_swing(rig, ((0.0, -0.18), (15.0, 0.0)), 25.0)
    at_switch, five_later = levels[14], levels[19]
    assert levels[0] < 0.05 < levels[4] < levels[9] < at_switch  # as it learns the lost damping
    assert at_switch > 0.2
    assert rig.subject.b_hat < rig.subject.p.leg.b_h  # the internal model: less damped than its own
    assert rig.difficulty  # and reports it (calibration cue)
    assert 0.4 * at_switch < five_later < 0.9 * at_switch  # relaxing as it relearns its leg
    # carried into the next trial: the internal model is learnt, not switched per trial
    next_trial = _free_swing(rig, ((0.0, 0.0),), 2.0)
    assert levels[-1] > 0.2 * at_switch
    assert next_trial[0] > 0.7 * levels[-1]  # where the last trial left it, not reset


def test_the_internal_model_learns_the_felt_inertia_and_damping():
    """Feedback-free identification from the motion: alone, the leg's own values; coupled, the
    exoskeleton's inertia and (with I_c < 0) its negative damping added."""
    p = population.draw(2)
    rig = SimRig(PlantTruth(), p, 1e-3, 2)
    _free_swing(rig, ((0.0, 0.0),), 15.0)
    baseline = rig.subject.I_hat, rig.subject.b_hat
    _free_swing(rig, ((0.0, -0.14),), 20.0)
    assist = rig.subject.I_hat, rig.subject.b_hat
    assert baseline[0] - p.leg.I_h == pytest.approx(0.22, abs=0.06)  # I_arm + I_e^d
    assert abs(baseline[1] - p.leg.b_h) < 0.1
    assert p.leg.I_h < assist[0] < baseline[0] - 0.08  # part of the exoskeleton compensated
    assert assist[1] < p.leg.b_h - 0.15  # Re Z_e^p < 0: negative damping (§2.2.3)


# ---- sprint trials: the catch-up, the drive, a lead kept in ASSIST (compiled loop: fast) ----

def _sprint(rig: SimRig, coupled: bool, I_c: float, Omega_ref: float) -> np.ndarray:
    """One 15 s sprint trial (compiled loop, equal sample for sample to the plain one)."""
    rig.start_trial(coupled, True)
    loop = TrialLoop(TrialSpec(15.0, coupled, True, ((0.0, I_c),), Omega_ref, 1.0), rig,
                     Controller(DriveModel(), ControllerParams()), Safety(SafetyLimits(), 1e-3),
                     1e-3)
    fast = FastTrial(loop)
    rows = fast.run(loop.n).copy()
    assert loop.safety.tripped is None
    return rows


def test_the_sprint_is_all_out_until_the_cursors_are_about_to_meet():
    # a person whose push follows neither the load nor the help it feels: all out is a_max
    p = replace(population.draw(3), tau_c=0.6, load_gain=0.0, slack=0.0)
    rig = SimRig(PlantTruth(), p, 1e-3, 3)
    sub = rig.subject
    rig.start_trial(False, True)
    loop = TrialLoop(TrialSpec(15.0, False, True, ((0.0, 0.0),), 2.4, 1.0), rig,
                     Controller(DriveModel(), ControllerParams()), Safety(SafetyLimits(), 1e-3),
                     1e-3)
    a_max, ended = sub.p.a_max, None
    while not loop.done and loop.task.t_c is None:
        loop.tick()
        if sub.sprinting:
            assert sub.effort == a_max
        elif ended is None:
            ended = loop.t
            e_seen, v_seen = sub.seen
            closing = v_seen - 2.4
            assert closing > 0 and e_seen < sub.p.tau_c * closing  # time to contact < tau_c
            assert sub.integ * p.K_i == pytest.approx(  # the drive its model says holds 2.4
                DRIVE_PER_DAMPING * sub.b_hat * 2.4, rel=0.01)
    assert ended is not None and loop.task.t_c is not None
    assert 1.0 < ended < loop.task.t_c  # eased off before the cursors met, not at the start
    while not loop.done:  # tracking: never all out again, never a negative drive
        loop.tick()
        assert sub.integ >= 0.0 and not sub.sprinting


def test_each_sprint_varies_around_the_person_and_free_swing_is_the_person():
    p = population.draw(5)
    a, b = Subject(p, 1e-3, 5), Subject(p, 1e-3, 5)
    runs = []
    for _ in range(8):
        a.start_trial(sprint=True)
        b.start_trial(sprint=True)
        assert a.p == b.p  # the same seed, the same sprints
        runs.append((a.p.a_max / p.a_max, a.p.K_e / p.K_e, a.p.tau_c / p.tau_c))
    ratios = np.array(runs)
    assert np.all(ratios.std(axis=0) > 0.05)  # vigour, gap gain and ease-off all vary
    assert np.all(np.abs(np.log(ratios).mean(axis=0)) < 0.5)  # around the person's own
    assert a.base == p and a.p.leg == p.leg  # the body does not change from trial to trial
    a.start_trial(sprint=False)
    assert a.p is p  # free swing (preferred speed, calibration): the person as drawn


def test_cocontraction_follows_the_drive():
    """Co-activation scales with the agonists' drive: the learnt level is all there while
    sprinting, none of it when the subject is not pushing."""
    p = population.draw(2)
    sub = Subject(p, 1e-3, 2)
    sub.start_trial(sprint=True)
    sub.cocontraction = 0.5
    sprinting = sub.step(0.3, 2.0, 0.0) - sub.tau
    assert sprinting == pytest.approx(-0.5 * (p.B_cc * 2.0 + p.K_cc * 0.3))
    sub.start_trial(sprint=False)
    sub.cocontraction = 0.5
    sub.prop_ms = 3.0 * p.Omega_comfort ** 2  # swinging well above its comfort: braking
    assert sub.step(0.3, 2.0, 0.0) - sub.tau == 0.0


def test_in_assist_the_subject_overshoots_and_stays_ahead():
    """The paper's right-plane zero (§3.2.4, Figure 11(c)): with the exoskeleton's energy the
    drive falls to nothing and the subject stays ahead of the target; without it, level."""
    p = population.draw(101)
    rig = SimRig(PlantTruth(), p, 1e-3, 101)
    e_ss: dict[str, list[float]] = {"U": [], "B": [], "A": []}
    for name, coupled, I_c in [("U", False, 0.0)] * 3 + [("B", True, 0.0)] * 3 + \
            [("A", True, -0.14)] * 4:
        rows = _sprint(rig, coupled, I_c, 1.2 * p.Omega_comfort)
        e_ss[name].append(float(rows[10000:, CH["e_x"]].mean()))  # steady state, 10-15 s
    mean = {k: float(np.mean(v)) for k, v in e_ss.items()}
    assert max(e_ss["A"]) < -0.1  # every ASSIST trial ahead of the target (e_x < 0) ...
    assert mean["A"] < min(mean["U"], mean["B"]) - 0.2  # ... by far more than without
    assert abs(mean["U"]) < 0.2 and abs(mean["B"]) < 0.2  # about level


def _swing_frequency(seed: int, sprint: bool) -> float:
    """Swing frequency (Hz, from the zero crossings of θ after the first 0.5 s) of the plain
    loop: the catch-up of an UNCOUPLED sprint to a fast target (until t_c, at most 6 s), or
    10 s of free swing."""
    p = population.draw(seed)
    rig = SimRig(PlantTruth(), p, 1e-3, seed)
    rig.start_trial(False, sprint)
    spec = TrialSpec(6.0 if sprint else 10.0, False, sprint, ((0.0, 0.0),),
                     1.4 * p.Omega_comfort if sprint else 0.0, 1.0)
    loop = TrialLoop(spec, rig, Controller(DriveModel(), ControllerParams()),
                     Safety(SafetyLimits(), 1e-3), 1e-3)
    theta = []
    while not loop.done and loop.task.t_c is None:
        theta.append(loop.tick()[CH["theta"]])
    th = np.array(theta[500:])
    cross = np.flatnonzero(np.signbit(th[:-1]) != np.signbit(th[1:]))
    assert len(cross) >= 5  # two swings at least
    return 0.5 * (len(cross) - 1) / ((cross[-1] - cross[0]) * 1e-3)


#: run with numba's JIT off, so that the model's constant can be changed between runs (the
#: compiled step has it built in)
_LEAD_OR_NOT = """
import json
import sys

sys.path.insert(0, sys.argv[1])
from test_subject import _swing_frequency

from exotrial.sim import subject

out = []
for lead in (subject.DRIVE_LEAD, 0.0):
    subject.DRIVE_LEAD = lead  # the interpreted step reads it each time
    out.append([(_swing_frequency(s, True), _swing_frequency(s, False)) for s in (2, 3)])
print(json.dumps(out))
"""


def test_the_drive_leads_the_leg_so_the_catch_up_swings_faster():
    """In fast cyclic movement activation leads the motion (the antagonist brakes the limb
    before it reverses): at full effort the drive turns before the leg does, an active
    stiffness that raises the catch-up's frequency; free swing, at little effort, barely
    changes. Without the lead the catch-up swung slower than free swing."""
    import json
    import os
    import subprocess
    import sys
    from pathlib import Path

    sub = Subject(population.draw(3), 1e-3, 3)
    sub.start_trial(sprint=True)
    assert sub.step(0.6, 0.5, 0.0) < 0.0  # still moving outward, already pushed back
    # subjects 2 and 3: their catch-up lasts several swings
    run = subprocess.run([sys.executable, "-c", _LEAD_OR_NOT, str(Path(__file__).parent)],
                         env={**os.environ, "NUMBA_DISABLE_JIT": "1"}, capture_output=True,
                         text=True, timeout=600, check=True)
    led, unled = json.loads(run.stdout)
    assert led == [[_swing_frequency(s, True), _swing_frequency(s, False)] for s in (2, 3)]
    for (sprint, free), (sprint0, free0) in zip(led, unled, strict=True):
        assert sprint > 1.03 * sprint0
        assert free == pytest.approx(free0, rel=0.01)


def test_a_weak_person_swings_comfortably_within_its_capacity():
    """Issue 31: sim2204 (strength 1.6 N·m, a brisk 2.33 rad/s drawn as its comfortable speed)
    could never sprint to the task's 1.2x of it. A comfortable speed is now at most
    TOP_SHARE of the person's top speed; a person well within it keeps its draw."""
    from exotrial.sim import population
    from exotrial.sim.capacity import TOP_SHARE, top_speed

    weak = population.draw(2204)
    assert weak.Omega_comfort == pytest.approx(TOP_SHARE * top_speed(weak))
    assert weak.Omega_comfort < 2.0 and 1.2 * weak.Omega_comfort < 0.75 * top_speed(weak)
    strong = population.draw(2201)
    assert strong.Omega_comfort == pytest.approx(1.95, abs=0.01)  # its uniform draw, kept
    assert strong.Omega_comfort < TOP_SHARE * top_speed(strong)


def test_the_weak_person_catches_the_target_in_its_sprints(tmp_path):
    import glob
    import subprocess
    import sys

    import h5py

    out = subprocess.run([sys.executable, "-m", "exotrial.cli.run", "--protocol",
                          "sprint-inertia-compensation", "--subject", "sim2204", "--seed",
                          "2204", "--out", str(tmp_path)], capture_output=True, text=True,
                         timeout=300)
    assert out.returncode == 0, out.stderr[-1500:]
    caught = total = 0
    for f in glob.glob(str(tmp_path / "sim2204" / "*" / "trial-*.h5")):
        with h5py.File(f) as h:
            if h.attrs["task"] == "sprint":
                total += 1
                caught += not math.isnan(h.attrs["t_c"])
    assert total == 21 and caught >= 17, (caught, total)  # 1 of 21 before the fix


#: six UNCOUPLED sprints of sim7204 (a slow gap closer: K_e 0.62) at 1.2x its comfortable speed:
#: the times to catch the target (None: not caught)
_SLOW_CLOSER = """
from exotrial.control.controller import Controller
from exotrial.control.params import ControllerParams, DriveModel
from exotrial.device.safety import Safety, SafetyLimits
from exotrial.device.trial import TrialLoop, TrialSpec
from exotrial.sim import population, subject
from exotrial.sim.rig import SimRig
from exotrial.sim.truth import PlantTruth



def sprints():
    p = population.draw(7204)
    rig = SimRig(PlantTruth(), p, 1e-3, 7204)
    ctl = Controller(DriveModel(), ControllerParams())
    t_c = []
    for _ in range(6):
        spec = TrialSpec(15.0, False, True, ((0.0, 0.0),), 1.2 * p.Omega_comfort, 1.0)
        loop = TrialLoop(spec, rig, ctl, Safety(SafetyLimits(), 1e-3), 1e-3)
        loop.run_fast()
        t_c.append(loop.task.t_c)
    return t_c
"""
_WITHOUT_AIM = _SLOW_CLOSER + """
import json

subject.AIM_PAST_S = 0.0  # the interpreted step reads it each time
print(json.dumps(sprints()))
"""


def test_the_subject_intercepts_the_target_so_a_slow_closer_catches_it():
    """Issue 31: a person with a low gap gain, wanting the target's speed plus K_e times the
    gap, closed the gap exponentially and never reached the target (sim7204: 3 of its 5
    UNCOUPLED trials). Aiming AIM_PAST_S of the target's travel past it until caught, it
    catches every one; without the aim (the same source interpreted) it misses half."""
    import json
    import os
    import subprocess
    import sys

    from exotrial.sim.subject import AIM_PAST_S

    assert AIM_PAST_S == 0.3
    run = subprocess.run([sys.executable, "-c", _WITHOUT_AIM],
                         env={**os.environ, "NUMBA_DISABLE_JIT": "1"}, capture_output=True,
                         text=True, timeout=600, check=True)
    without = json.loads(run.stdout)
    ns: dict = {}
    exec(_SLOW_CLOSER, ns)  # the same trials, compiled, with the aim
    with_aim = ns["sprints"]()
    assert all(t is not None for t in with_aim), with_aim
    assert sum(t is None for t in without) >= 2, without


def test_the_aim_past_the_target_holds_until_the_cursor_reaches_it():
    from exotrial.sim.subject import AIM_PAST_S, Subj, speed_error

    sub = Subject(population.draw(3), 4e-3, 3)
    sub.start_trial(sprint=True)
    s, vis = sub.s, sub.vis
    s[Subj.sprinting], s[Subj.Omega_ref_seen] = 0.0, 2.5
    K_e, share = s[Subj.K_e], s[Subj.lead_share]

    def error_seeing(e_x: float) -> float:
        vis[int(s[Subj.vi])] = (e_x, 2.5)
        return speed_error(s, vis, 2.5)

    assert error_seeing(0.2) == pytest.approx(K_e * (0.2 + AIM_PAST_S * 2.5))  # behind: aims past
    assert error_seeing(-0.1) == pytest.approx(K_e * share * -0.1)  # reached it: caught
    assert error_seeing(0.2) == pytest.approx(K_e * 0.2)  # behind again later: plain gap
    sub.start_trial(sprint=True)  # a new trial (its own gap gain): a new interception
    s[Subj.sprinting], s[Subj.Omega_ref_seen] = 0.0, 2.5
    assert error_seeing(0.2) == pytest.approx(s[Subj.K_e] * (0.2 + AIM_PAST_S * 2.5))
