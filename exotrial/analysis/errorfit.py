"""Second-order model of the position-error response (paper eqs. 15-19).

``F_E(s) = E(s)/X_ref(s) = K_E s (s + α_E) / (s² + 2 ζ_E ω_n,E s + ω_n,E²)`` (eq. 18). With the
ramp ``x_ref = Ω_ref t``, ``E(s) = Ω_ref F_E(s)/s²`` (eq. 16), i.e. e_x is the step response of
``Ω_ref K_E (s + α_E)/(s² + 2ζω s + ω²)``; its final value is ``Ω_ref K_E α_E / ω²`` (eq. 17).
The paper fitted with Matlab's fminsearch; we use scipy's least_squares (bounded, robust to
the starting point) on the decimated e_x. ``σ_E = ζ_E ω_n,E`` (eq. 19).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import optimize


@dataclass(frozen=True)
class ErrorFit:
    K_E: float
    zeta_E: float
    omega_nE: float
    alpha_E: float
    rms_residual: float

    @property
    def sigma_E(self) -> float:
        return self.zeta_E * self.omega_nE  # eq. (19)


def _poles(zeta: float, wn: float) -> tuple[complex, complex, complex, float]:
    """λ1,2 of eq. (18), sqrt(ζ² - 1) and the ζ they were computed with."""
    if abs(zeta - 1.0) < 1e-6:
        zeta = 1.0 + 1e-6  # repeated pole: nudge (the fit cannot tell the difference)
    disc = np.sqrt(complex(zeta * zeta - 1.0))
    return wn * (-zeta + disc), wn * (-zeta - disc), disc, zeta


def model_error(t: np.ndarray, Omega_ref: float, K_E: float, zeta: float, wn: float,
                alpha: float) -> np.ndarray:
    """e_x(t) of eqs. (16)-(18) for a ramp target, in closed form by partial fractions:
    ``Ω K (s+α) / (s (s-λ1)(s-λ2))`` with λ1,2 the poles of eq. (18)."""
    l1, l2, _, _ = _poles(zeta, wn)
    tt = t - t[0]
    y = (alpha / (l1 * l2) + (l1 + alpha) / (l1 * (l1 - l2)) * np.exp(l1 * tt)
         + (l2 + alpha) / (l2 * (l2 - l1)) * np.exp(l2 * tt))
    return Omega_ref * K_E * y.real


def model_error_jacobian(t: np.ndarray, Omega_ref: float, K_E: float, zeta: float, wn: float,
                         alpha: float) -> np.ndarray:
    """∂e_x/∂(K_E, ζ_E, ω_n,E, α_E) of :func:`model_error`, (len(t), 4), differentiated in
    closed form through the poles (a quarter of the model evaluations a finite-difference
    Jacobian needs; tests/test_analysis.py checks it against one)."""
    l1, l2, disc, zeta = _poles(zeta, wn)
    tt = t - t[0]
    e1, e2 = np.exp(l1 * tt), np.exp(l2 * tt)
    d12 = l1 - l2
    g1, g2 = (l1 + alpha) / (l1 * d12), (l2 + alpha) / (-l2 * d12)
    y = alpha / (l1 * l2) + g1 * e1 + g2 * e2
    dg1 = (l1 * d12 - (l1 + alpha) * (2 * l1 - l2)) / (l1 * d12) ** 2  # ∂g1/∂λ1
    dg2 = (-l2 * d12 - (l2 + alpha) * (2 * l2 - l1)) / (l2 * d12) ** 2  # ∂g2/∂λ2
    dy_dl1 = -alpha / (l1 * l1 * l2) + (dg1 + g1 * tt) * e1 + (l2 + alpha) / (l2 * d12**2) * e2
    dy_dl2 = -alpha / (l1 * l2 * l2) + (l1 + alpha) / (l1 * d12**2) * e1 + (dg2 + g2 * tt) * e2
    dy_dzeta = dy_dl1 * wn * (-1 + zeta / disc) + dy_dl2 * wn * (-1 - zeta / disc)
    dy_dwn = dy_dl1 * (-zeta + disc) + dy_dl2 * (-zeta - disc)
    dy_dalpha = 1 / (l1 * l2) + e1 / (l1 * d12) - e2 / (l2 * d12)
    k = Omega_ref * K_E
    return np.column_stack([Omega_ref * y.real, k * dy_dzeta.real, k * dy_dwn.real,
                            k * dy_dalpha.real])


def fit_error_response(t: np.ndarray, e_x: np.ndarray, Omega_ref: float,
                       step: int = 20) -> ErrorFit | None:
    """Fit K_E, ζ_E, ω_n,E, α_E to a trial's e_x; None if the fit fails."""
    if Omega_ref <= 0 or len(t) < 50:
        return None
    td, ed = t[::step], e_x[::step]

    def resid(p):
        return model_error(td, Omega_ref, *p) - ed

    def jac(p):
        return model_error_jacobian(td, Omega_ref, *p)

    best = None
    for z0, w0 in ((0.7, 1.0), (0.4, 2.0), (1.2, 0.6)):
        try:
            r = optimize.least_squares(resid, [1.0, z0, w0, 0.0], jac=jac,
                                       bounds=([0.01, 0.05, 0.05, -5.0], [10.0, 5.0, 20.0, 5.0]))
        except (ValueError, np.linalg.LinAlgError):
            continue
        if best is None or r.cost < best.cost:
            best = r
    if best is None or not best.success:
        return None
    K, z, w, a = best.x
    return ErrorFit(float(K), float(z), float(w), float(a),
                    float(np.sqrt(np.mean(best.fun**2))))
