"""Admittance model (eqs. 1-3) integrated by the 4th-order predictor-corrector (eqs. 4-7).

The model is ``I_e^d θ̈ + b̄ θ̇ + k̄ θ = τ_net`` with state ``q = [θ, θ̇, ξ]``, ``ξ = ∫θ dt``.
Its virtual damping and stiffness cancel the arm's (``b̄ = -b_arm``, ``k̄ = -k_arm``, §2.2.2),
so the model is unstable on its own (negative stiffness): hence a multistep method able to
follow unstable components [27].

Derivation of the coefficients. With ``f = θ̈`` and ``s = t + uT``:

* ``θ(t+T) - θ(t) - T θ̇(t) = T² ∫₀¹ (1-u) f(t+uT) du``  (Taylor with integral remainder)
* ``T θ̇(t+T) - [θ(t+T) - θ(t)] = T² ∫₀¹ u f(t+uT) du``

Replacing f by its cubic interpolant gives eqs. (4)-(7): through u = 0, -1, -2, -3 (the
Adams-Bashforth predictor, f at t ... t-3T) or u = 1, 0, -1, -2 (the Adams-Moulton corrector, f
at t+T ... t-2T). Integrating each Lagrange basis polynomial L_i against (1-u) gives α_i / β_i,
and against u gives α'_i / β'_i. :func:`coefficients` computes them exactly:

    α  = [323, -264, 159, -38]/360     α' = [502, -621, 396, -97]/360
    β  = [ 38,  171, -36,   7]/360     β' = [ 97,  114, -39,   8]/360

Order. Dividing eq. (5)/(7) by T costs one order, so with an interpolant through m nodes the
global error is O(T^m): four terms in the sums (k - 1 = 4 in the paper's notation) give the
fourth order the paper names; three terms give third order (measured in
tests/test_admittance.py).
"""

from __future__ import annotations

from enum import auto
from fractions import Fraction

import numpy as np

from ..jit.compiler import njit
from ..jit.layout import Layout, array, field


def _lagrange_integrals(nodes: tuple[int, ...]) -> tuple[list[Fraction], list[Fraction]]:
    """∫₀¹ (1-u) L_i(u) du and ∫₀¹ u L_i(u) du for the Lagrange basis on integer ``nodes``."""
    w_pos: list[Fraction] = []
    w_vel: list[Fraction] = []
    for i, ui in enumerate(nodes):
        poly = [Fraction(1)]  # coefficients, lowest power first
        for j, uj in enumerate(nodes):
            if j == i:
                continue
            denom = Fraction(ui - uj)
            poly = [a / denom for a in _mul(poly, [Fraction(-uj), Fraction(1)])]
        moments = [Fraction(1, k + 1) for k in range(len(poly) + 1)]  # ∫₀¹ u^k du
        int_p = sum((c * moments[k] for k, c in enumerate(poly)), Fraction(0))
        int_up = sum((c * moments[k + 1] for k, c in enumerate(poly)), Fraction(0))
        w_pos.append(int_p - int_up)
        w_vel.append(int_up)
    return w_pos, w_vel


def _mul(a: list[Fraction], b: list[Fraction]) -> list[Fraction]:
    out = [Fraction(0)] * (len(a) + len(b) - 1)
    for i, x in enumerate(a):
        for j, y in enumerate(b):
            out[i + j] += x * y
    return out


def coefficients() -> dict[str, list[Fraction]]:
    """α, α' (predictor, f at t ... t-3T) and β, β' (corrector, f at t+T ... t-2T)."""
    alpha, alpha_v = _lagrange_integrals((0, -1, -2, -3))
    beta, beta_v = _lagrange_integrals((1, 0, -1, -2))
    return {"alpha": alpha, "alpha_v": alpha_v, "beta": beta, "beta_v": beta_v}


_C = {k: [float(x) for x in v] for k, v in coefficients().items()}
A1, A2, A3, A4 = _C["alpha"]
AV1, AV2, AV3, AV4 = _C["alpha_v"]
B1, B2, B3, B4 = _C["beta"]
BV1, BV2, BV3, BV4 = _C["beta_v"]


class Adm(Layout):
    """The predictor-corrector's state: the period, ``f``'s linear map, then q and f's history
    (f0 = f(t), f1 = f(t-T), ...)."""

    T = auto()
    c_theta = auto()
    c_omega = auto()
    c_u = auto()
    theta = auto()
    omega = auto()
    xi = auto()
    f0 = auto()
    f1 = auto()
    f2 = auto()
    f3 = auto()


@njit(inline=True)
def admittance_step(a, u):
    """Advance one period with input u(t+T); return the new f = θ̈(t+T)."""
    Ts = a[Adm.T]
    T2 = Ts * Ts
    th, om = a[Adm.theta], a[Adm.omega]
    f0, f1, f2, f3 = a[Adm.f0], a[Adm.f1], a[Adm.f2], a[Adm.f3]
    # P: eqs. (4), (5)
    th_p = th + Ts * om + T2 * (A1 * f0 + A2 * f1 + A3 * f2 + A4 * f3)
    om_p = (th_p - th + T2 * (AV1 * f0 + AV2 * f1 + AV3 * f2 + AV4 * f3)) / Ts
    # E
    c_th, c_om, cu = a[Adm.c_theta], a[Adm.c_omega], a[Adm.c_u] * u
    f_p = c_th * th_p + c_om * om_p + cu
    # C: eqs. (6), (7)
    th_c = th + Ts * om + T2 * (B1 * f_p + B2 * f0 + B3 * f1 + B4 * f2)
    om_c = (th_c - th + T2 * (BV1 * f_p + BV2 * f0 + BV3 * f1 + BV4 * f2)) / Ts
    # E
    f_c = c_th * th_c + c_om * om_c + cu
    a[Adm.xi] += 0.5 * Ts * (th + th_c)
    a[Adm.theta], a[Adm.omega] = th_c, om_c
    a[Adm.f3], a[Adm.f2], a[Adm.f1], a[Adm.f0] = f2, f1, f0, f_c
    return f_c


class PredictorCorrector:
    """PECE integration of θ̈ = f(θ, θ̇, input) in the second-order form of eqs. (4)-(7): a
    named view over the state array ``a`` (:class:`Adm`) that :func:`admittance_step` advances.

    ``f`` is given as the linear map ``f = c_theta·θ + c_omega·θ̇ + c_u·u`` so that the 1 kHz
    step stays scalar arithmetic. ξ = ∫θ is advanced by the trapezoidal rule (§2.2.1).
    """

    __slots__ = ("_state",)

    def __init__(self, T: float, c_theta: float, c_omega: float, c_u: float):
        self._state = array(Adm, T=T, c_theta=c_theta, c_omega=c_omega, c_u=c_u)
        self.reset(0.0, 0.0, 0.0)

    @property
    def a(self) -> np.ndarray:
        """The state array the compiled controller advances in place."""
        return self._state

    T = field(Adm.T, "Period, s.")
    c_theta = field(Adm.c_theta, "f's gain on θ, 1/s².")
    c_omega = field(Adm.c_omega, "f's gain on θ̇, 1/s.")
    c_u = field(Adm.c_u, "f's gain on the input.")
    theta = field(Adm.theta, "Reference angle θ_r, rad.")
    omega = field(Adm.omega, "Reference velocity θ̇_r, rad/s.")
    xi = field(Adm.xi, "Reference angle integral ξ_r, rad·s.")
    f0 = field(Adm.f0, "f(t), rad/s².")
    f1 = field(Adm.f1, "f(t - T), rad/s².")
    f2 = field(Adm.f2, "f(t - 2T), rad/s².")
    f3 = field(Adm.f3, "f(t - 3T), rad/s².")

    def reset(self, theta: float, omega: float, u: float) -> None:
        """Restart from rest-history at (θ, θ̇) with input u: no jump in the reference."""
        a = self._state
        a[Adm.theta], a[Adm.omega], a[Adm.xi] = theta, omega, 0.0
        f = self.c_theta * theta + self.c_omega * omega + self.c_u * u
        a[Adm.f0] = a[Adm.f1] = a[Adm.f2] = a[Adm.f3] = f  # f(t), f(t-T), f(t-2T), f(t-3T)

    def step(self, u: float) -> float:
        """Advance one period with input u(t+T); return the new f = θ̈(t+T)."""
        return admittance_step(self._state, float(u))


class AdmittanceModel(PredictorCorrector):
    """Eq. (1): I_e^d θ̈ = τ_net - b̄ θ̇ - k̄ θ, with b̄ = -b_arm, k̄ = -k_arm by default."""

    __slots__ = ("I_e_d", "b_bar", "k_bar")

    def __init__(self, T: float, I_e_d: float, b_bar: float, k_bar: float):
        super().__init__(T, -k_bar / I_e_d, -b_bar / I_e_d, 1.0 / I_e_d)
        self.I_e_d, self.b_bar, self.k_bar = I_e_d, b_bar, k_bar
