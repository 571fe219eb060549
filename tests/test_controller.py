"""The controller against the simulated rig: fidelity, impedance, compensator, stability."""

import math

import numpy as np
import pytest

from exotrial.control.controller import Controller, LowPass
from exotrial.control.design import design
from exotrial.control.impedance import port_impedance
from exotrial.control.params import ControllerParams, DriveModel, LegParams
from exotrial.sim.impedance import measure_impedance
from exotrial.sim.plant import Mechanics
from exotrial.sim.truth import PlantTruth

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
    d = design(DriveModel(), ControllerParams())
    lp = LowPass(d.sos)
    out = [lp.step(1.0) for _ in range(3000)]
    assert out[-1] == pytest.approx(1.0, abs=1e-6)  # unit DC gain
    ctl = Controller(DriveModel(), ControllerParams())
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
    drive = DriveModel() if coupled_leg else DriveModel(k_arm=0.0)
    params = ControllerParams()
    ctl = Controller(drive, params)
    ctl.I_c = ic
    truth = PlantTruth.from_model(drive)
    alone = truth.model_copy(update={"k_b": 0.0, "b_b": 0.0})  # brace open: nothing attached
    mech = Mechanics(truth if coupled_leg else alone, LegParams(), coupled=True)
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


def _alone_time_to(limit_rad: float, ic: float, seed: int, seconds: float) -> float | None:
    """Exoskeleton alone (strap off, real sensors: IMU bias and noise, torque noise): the time
    its arm takes to swing past ``limit_rad`` by itself, or None."""
    from exotrial.sim import population
    from exotrial.sim.rig import SimRig

    rig = SimRig(PlantTruth(), population.draw(seed), 1e-3, seed)
    rig.strap_off()
    ctl = Controller(DriveModel(), ControllerParams())
    ctl.I_c = ic
    for k in range(round(seconds / 1e-3)):
        rig.write(ctl.step(*rig.read()[:3]))
        rig.advance()
        if abs(rig.mech.th) > limit_rad:
            return k * 1e-3
    return None


def test_exoskeleton_alone_unstable_with_a_subject_stable():
    # Small signal, our exoskeleton alone is a free inertia down to I_c = -0.22: with perfect
    # tracking its motion obeys (0.22 + I_c·H_lo(s)) s² θ = 0, and |I_c·H_lo| < 0.22 on the
    # jω axis keeps every root stable whatever the sensing lag (small gain; Routh agrees).
    assert _free_decay(0.0, coupled_leg=False) < 1.05
    assert _free_decay(-0.14, coupled_leg=False) < 1.05
    assert _free_decay(-0.30, coupled_leg=False) > 3.0
    # With real sensors it cannot stay put at -0.14, §4.1: nothing restores it, and the
    # positive acceleration feedback turns the IMU's bias and noise into torque. Measured:
    # 1 rad in 2.3-4.8 s (seeds 1-5) at -0.14; at I_c = 0 under 0.07 rad in 6 s.
    for seed in (1, 2, 3):
        assert _alone_time_to(0.5, 0.0, seed, 6.0) is None
        runaway = _alone_time_to(1.0, -0.14, seed, 6.0)
        assert runaway is not None and runaway < 5.0
    # coupled to a simulated subject (passive leg + sensorimotor control) it stays bounded
    from exotrial.device.safety import Safety, SafetyLimits
    from exotrial.device.trial import CH, TrialLoop, TrialSpec
    from exotrial.sim import population
    from exotrial.sim.rig import SimRig

    rig = SimRig(PlantTruth(), population.draw(3), 1e-3, 3)
    spec = TrialSpec(15.0, True, True, ((0.0, -0.14),), 2.2, 1.0)
    loop = TrialLoop(spec, rig, Controller(DriveModel(), ControllerParams()),
                     Safety(SafetyLimits(), 1e-3), 1e-3)
    data = loop.run_fast()
    assert loop.safety.tripped is None and len(data) == 15000
    assert np.abs(data[:, CH["omega"]]).max() < 10


def _growth_rate(ic: float, seconds: float = 10.0) -> float:
    """Passive leg on the simulated rig after a push: growth rate (1/s) of the swing's peaks."""
    drive, params = DriveModel(), ControllerParams()
    ctl = Controller(drive, params)
    ctl.I_c = ic
    mech = Mechanics(PlantTruth.from_model(drive), LegParams(), coupled=True)
    mech.set_state(0.05, 0.5)
    ctl.reset(0.05, 0.5)
    om = np.empty(round(seconds / params.dt))
    for k in range(len(om)):
        mech.step(ctl.step(mech.th, mech.tau_s, mech.acc), 0.0, params.dt)
        om[k] = abs(mech.om)
    early, late = om[2000:4000].max(), om[-2000:].max()  # peaks around t = 3 s and t = 9 s
    return math.log(late / early) / (seconds - 4.0)


def test_most_negative_stable_ic_for_a_passive_leg():
    # The passive leg (no muscle) is stable only while the exoskeleton's negative damping is
    # below the leg's own; the subject's control must do the rest (§4.1). The linear model's
    # boundary and the simulated rig's agree.
    from exotrial.control.stability import most_negative_stable_ic

    model = most_negative_stable_ic(LegParams())
    grid = np.round(np.arange(-0.06, -0.165, -0.01), 2)
    rates = [_growth_rate(ic) for ic in grid]
    simulated = min(ic for ic, r in zip(grid, rates, strict=True) if r < 0)
    print(f"most negative stable I_c, default passive leg: model {model:.3f}, simulated "
          f"{simulated:.2f} kg m^2 (growth rates {np.round(rates, 3)} 1/s)")
    assert -0.14 < model < -0.10
    assert abs(simulated - model) <= 0.02
    assert rates == sorted(rates)  # more compensation, less stable


@pytest.mark.parametrize("drive, params", [
    (DriveModel(), ControllerParams()),
    (DriveModel(J_m=0.03, b_m=0.4), ControllerParams(lq_theta_max=0.01, lq_u_max=8.0)),
], ids=["default", "other-drive"])
def test_lq_design_equals_python_control(drive, params):
    """Our dlqr (scipy's Riccati solver) against python-control's, the field reference."""
    import control

    from exotrial.control.design import dlqr, drive_model, lq_problem

    Ad, Bd = drive_model(drive.J_m + drive.J_p, drive.b_m, params.dt)
    A3, B3, Q, R = lq_problem(Ad, Bd, params)
    K, S, E = dlqr(A3, B3, Q, R)
    K_ref, S_ref, E_ref = control.dlqr(A3, B3, Q, R)
    np.testing.assert_allclose(K, K_ref, rtol=1e-9)
    np.testing.assert_allclose(S, S_ref, rtol=1e-9)
    np.testing.assert_allclose(np.sort_complex(E), np.sort_complex(E_ref), rtol=1e-9)
    np.testing.assert_allclose(design(drive, params).K, K_ref[0], rtol=1e-9)
