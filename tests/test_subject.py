"""The simulated subject: what it feels decides how it stiffens and when it reports difficulty."""

import pytest

from exotrial.control.controller import Controller
from exotrial.control.params import ControllerParams, DriveModel
from exotrial.device.safety import Safety, SafetyLimits
from exotrial.device.trial import TrialLoop, TrialSpec
from exotrial.sim.rig import SimRig
from exotrial.sim.subject import SubjectParams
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
    rig = SimRig(PlantTruth(), SubjectParams.draw(2), 1e-3, 2)
    levels = _free_swing(rig, ((0.0, 0.0),), 15.0)
    assert max(levels) < 0.05
    assert not rig.difficulty


def test_negative_damping_makes_the_subject_stiffen_and_relax_as_it_relearns():
    rig = SimRig(PlantTruth(), SubjectParams.draw(2), 1e-3, 2)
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
    assert next_trial[0] > 0.25 * at_switch


def test_the_internal_model_learns_the_felt_inertia_and_damping():
    """Feedback-free identification from the motion: alone, the leg's own values; coupled, the
    exoskeleton's inertia and (with I_c < 0) its negative damping added."""
    p = SubjectParams.draw(2)
    rig = SimRig(PlantTruth(), p, 1e-3, 2)
    _free_swing(rig, ((0.0, 0.0),), 15.0)
    baseline = rig.subject.I_hat, rig.subject.b_hat
    _free_swing(rig, ((0.0, -0.14),), 20.0)
    assist = rig.subject.I_hat, rig.subject.b_hat
    assert baseline[0] - p.leg.I_h == pytest.approx(0.22, abs=0.06)  # I_arm + I_e^d
    assert abs(baseline[1] - p.leg.b_h) < 0.1
    assert p.leg.I_h < assist[0] < baseline[0] - 0.08  # part of the exoskeleton compensated
    assert assist[1] < p.leg.b_h - 0.15  # Re Z_e^p < 0: negative damping (§2.2.3)
