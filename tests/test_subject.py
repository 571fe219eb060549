"""The simulated subject: what it feels decides how it stiffens and when it reports difficulty."""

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


def test_negative_damping_makes_the_subject_stiffen_and_relax_slowly():
    rig = SimRig(PlantTruth(), SubjectParams.draw(2), 1e-3, 2)
    # 15 s at a strong compensation, then I_c removed without the subject being told
    levels = _free_swing(rig, ((0.0, -0.18), (15.0, 0.0)), 25.0)
    at_switch, five_later = levels[14], levels[19]
    assert at_switch > 0.3  # braking to reverse the leg: it co-contracts
    assert rig.difficulty  # and reports it (calibration cue)
    assert 0.5 * at_switch < five_later < at_switch  # relaxing, slowly (20 s time constant)
    # carried into the next trial, like a learnt defensive strategy
    next_trial = _free_swing(rig, ((0.0, 0.0),), 2.0)
    assert next_trial[0] > 0.3 * at_switch
