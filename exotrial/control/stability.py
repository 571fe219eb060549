"""Coupled stability of the leg and the exoskeleton with emulated inertia compensation (§4.1).

Linear model, perfect tracking and a rigid brace: the user side sees the port impedance of
:func:`exotrial.control.impedance.port_impedance`, so a passive leg (inertia I_h, damping b_h,
stiffness k_h plus gravity k_grav, linearised about hanging) coupled to the exoskeleton obeys

    ((I_arm + I_e^d + I_h) + I_c·H_lo(s)) s² + b_h s + (k_h + k_grav) = 0,

with H_lo the compensator's Butterworth low-pass. Multiplying by H_lo's denominator gives a
polynomial; the coupled system is stable while all its roots are in the left half-plane.
Without the leg (I_h = b_h = k = 0) the polynomial's roots besides s = 0 stay stable down to
I_c = -(I_arm + I_e^d): the exoskeleton alone is then a free inertia, see tests.
"""

from __future__ import annotations

import numpy as np
from scipy import signal

from .params import ControllerParams, DriveModel, LegParams

#: I_arm + I_e^d (0.22 kg·m², paper §2.2.2), from the parameters' one definition
NET_INERTIA = DriveModel().I_arm + ControllerParams().I_e_d


def coupled_poles(I_c: float, leg: LegParams, I_net: float = NET_INERTIA,
                  cutoff_hz: float = 4.0, order: int = 4) -> np.ndarray:
    """Roots (1/s) of the passive leg coupled to the exoskeleton at gain I_c."""
    b, a = signal.butter(order, 2 * np.pi * cutoff_hz, analog=True)
    N, D, s = np.poly1d(b), np.poly1d(a), np.poly1d([1.0, 0.0])
    poly = ((I_net + leg.I_h) * D + I_c * N) * s * s + leg.b_h * D * s + (leg.k_h + leg.k_grav) * D
    return poly.r


def most_negative_stable_ic(leg: LegParams, I_net: float = NET_INERTIA,
                            cutoff_hz: float = 4.0, order: int = 4, tol: float = 1e-4) -> float:
    """The most negative I_c (kg·m²) for which the passive leg and exoskeleton stay stable.

    The growth rate rises monotonically as I_c goes negative (the port's negative damping,
    Re Z < 0, outgrows the leg's own), so bisection finds the boundary."""
    def stable(ic: float) -> bool:
        return bool(np.max(coupled_poles(ic, leg, I_net, cutoff_hz, order).real) < 0.0)

    lo, hi = -(I_net + leg.I_h), 0.0  # unstable at lo (net inertia gone), stable at 0
    if not stable(hi):
        raise ValueError("the passive leg is unstable without compensation")
    while hi - lo > tol:
        mid = 0.5 * (lo + hi)
        lo, hi = (lo, mid) if stable(mid) else (mid, hi)
    return hi
