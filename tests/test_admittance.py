"""Predictor-corrector (eqs. 4-7): exact coefficients, fourth order, unstable systems."""

import math
from fractions import Fraction as F  # noqa: N817

import pytest

from exotrial.control.admittance import AdmittanceModel, PredictorCorrector, coefficients


def test_coefficients_are_the_derived_fractions():
    c = coefficients()
    assert c["alpha"] == [F(x, 360) for x in (323, -264, 159, -38)]
    assert c["alpha_v"] == [F(x, 360) for x in (502, -621, 396, -97)]
    assert c["beta"] == [F(x, 360) for x in (38, 171, -36, 7)]
    assert c["beta_v"] == [F(x, 360) for x in (97, 114, -39, 8)]
    # consistency: the weights integrate constants exactly, ∫(1-u) = ∫u = 1/2
    assert all(sum(v) == F(1, 2) for v in c.values())


def _error(T, w2, t_end=1.0):
    """Integrate θ̈ = -w2·θ from θ=1, θ̇=0 (history from the exact solution); error at t_end."""
    pc = PredictorCorrector(T, -w2, 0.0, 0.0)
    if w2 > 0:
        w = math.sqrt(w2)
        exact = (lambda t: math.cos(w * t), lambda t: -w * math.sin(w * t))
    else:
        w = math.sqrt(-w2)
        exact = (lambda t: math.cosh(w * t), lambda t: w * math.sinh(w * t))
    pc.theta, pc.omega = 1.0, 0.0
    pc.f0, pc.f1, pc.f2, pc.f3 = (-w2 * exact[0](-k * T) for k in range(4))
    n = round(t_end / T)
    for _ in range(n):
        pc.step(0.0)
    return abs(pc.theta - exact[0](n * T)) / abs(exact[0](n * T))


@pytest.mark.parametrize("w2", [(2 * math.pi * 2) ** 2, -(9.3**2)])  # oscillator, unstable
def test_fourth_order_convergence(w2):
    e1, e2 = _error(0.008, w2), _error(0.004, w2)
    order = math.log2(e1 / e2)
    assert order > 3.7, order  # at least fourth order (the oscillator shows fifth)


def test_unstable_negative_stiffness_followed_accurately():
    # the BASELINE admittance model alone: k̄ = -k_arm makes it grow as cosh(√(k_arm/I_e^d) t)
    assert _error(0.001, -(3.0 / 0.035), t_end=0.5) < 1e-9


def test_admittance_is_eq1():
    m = AdmittanceModel(0.001, I_e_d=0.035, b_bar=-0.08, k_bar=-3.0)
    m.reset(0.1, 0.2, 0.0)
    f = m.step(0.5)
    expected = (0.5 + 0.08 * m.omega + 3.0 * m.theta) / 0.035
    assert f == pytest.approx(expected, rel=1e-12)
