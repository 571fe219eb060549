"""The controller against the simulated rig: fidelity, impedance, compensator, stability."""

import math

import numpy as np
import pytest

from exotrial.device.controller import Controller, LowPass
from exotrial.device.design import design
from exotrial.device.impedance import measure_impedance, port_impedance
from exotrial.device.params import ControllerParams, DriveParams, LegParams
from exotrial.device.plant import Mechanics

NET = 0.22  # I_arm + I_e^d


def test_tracking_fidelity_2hz():
    _, r2 = measure_impedance(2.0, 0.0)
    assert r2 >= 0.99  # paper: 99.3 %


def test_port_impedance_closed_form():
    f = np.linspace(0.3, 3, 10)
    for ic in (-0.05, -0.14, -0.22):
        Z = port_impedance(f, ic)
        assert np.all(Z.real < 0)
    assert np.allclose(port_impedance(f, 0.0), 1j * 2 * np.pi * f * NET)


@pytest.mark.parametrize("frac", [0.0, -0.25, -0.5, -0.75, -1.0])
def test_measured_impedance_matches_model(frac):
    ic = frac * NET
    for f in (0.3, 1.0, 2.0, 3.0):
        Z, _ = measure_impedance(f, ic, cycles=4, settle_cycles=2)
        Zm = port_impedance(f, ic)[0]
        assert abs(Z - Zm) / abs(Zm) < 0.05, (f, ic, Z, Zm)  # issue: within 5 %
        if ic < 0:
            assert Z.real < 0


def test_filter_is_butterworth_and_ic_switch_does_not_jump():
    d = design(DriveParams(), ControllerParams())
    lp = LowPass(d.sos)
    out = [lp.step(1.0) for _ in range(3000)]
    assert out[-1] == pytest.approx(1.0, abs=1e-6)  # unit DC gain
    ctl = Controller(DriveParams(), ControllerParams())
    ctl.I_c = -0.14
    a = [math.sin(2 * math.pi * 1.0 * k * 1e-3) * 20 for k in range(2000)]
    af = []
    for k, x in enumerate(a):
        if k == 1000:
            ctl.I_c = 0.0  # catch trial switch
        ctl.step(0.0, 0.0, x)
        af.append(ctl.a_f)
    jumps = np.abs(np.diff(af))
    assert jumps[999] < 3 * np.median(jumps)  # filter output continuous across the switch
    assert ctl.tau_ic == 0.0


def _free_decay(ic: float, coupled_leg: bool, seconds: float = 4.0) -> float:
    """Growth of |θ̇| (last second's peak / the 0.5 rad/s push), passive leg or exo alone."""
    # alone: arm horizontal-axis test (no gravity), so free drift is not mistaken for divergence
    drive = DriveParams() if coupled_leg else DriveParams(k_arm=0.0)
    params = ControllerParams()
    ctl = Controller(drive, params)
    ctl.I_c = ic
    alone = drive.model_copy(update={"k_b": 0.0, "b_b": 0.0})  # brace open: nothing attached
    mech = Mechanics(drive if coupled_leg else alone, LegParams(), coupled=True)
    mech.set_state(0.05, 0.5)
    ctl.reset(0.05, 0.5)
    n = round(seconds / params.dt)
    peak = 0.0
    for k in range(n):
        tau = ctl.step(mech.th, mech.tau_s, mech.acc)
        mech.step(tau, 0.0, params.dt)
        if k > n - 1000:
            peak = max(peak, abs(mech.om))
        if abs(mech.om) > 20:
            return math.inf
    return peak / 0.5


def test_exoskeleton_alone_unstable_with_a_subject_stable():
    # Our simulated exoskeleton alone is a free inertia down to I_c = -0.22 (its own net
    # inertia: Routh on 0.22 + I_c·H_lo(s) = 0) and diverges beyond; the paper's rig, with more
    # sensing lag, diverged alone at -0.14 (§4.1). Reported in the issue note.
    assert _free_decay(0.0, coupled_leg=False) < 1.05
    assert _free_decay(-0.14, coupled_leg=False) < 1.05
    assert _free_decay(-0.30, coupled_leg=False) > 3.0
    # coupled to a simulated subject (passive leg + sensorimotor control) it stays bounded
    from exotrial.device.safety import Safety, SafetyLimits
    from exotrial.device.simrig import SimRig
    from exotrial.device.subject import SubjectParams
    from exotrial.device.trial import CH, TrialLoop, TrialSpec

    rig = SimRig(DriveParams(), SubjectParams.draw(3), 1e-3, 3)
    spec = TrialSpec(15.0, True, True, ((0.0, -0.14),), 2.2, 1.0)
    loop = TrialLoop(spec, rig, Controller(DriveParams(), ControllerParams()),
                     Safety(SafetyLimits(), 1e-3), 1e-3)
    data = loop.run_fast()
    assert loop.safety.tripped is None and len(data) == 15000
    assert np.abs(data[:, CH["omega"]]).max() < 10


def test_most_negative_stable_ic_for_a_passive_leg():
    # The passive leg alone (no muscle) is stable only while the exoskeleton's negative
    # damping is below the leg's own: the subject's control must do the rest (§4.1).
    stable = [ic for ic in np.arange(0.0, -0.3, -0.02) if _free_decay(ic, True, 3.0) < 1.0]
    most = min(stable)
    print(f"most negative stable I_c for the default passive leg: {most:.2f} kg m^2")
    assert -0.14 < most < 0.0
