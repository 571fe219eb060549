"""Port impedance Z_e^p(jω) of the exoskeleton at the user's port P (§2.2.3, Figure 4).

Model: with perfect tracking of the admittance model, the user feels
``Z(jω) = jω (I_arm + I_e^d + I_c·H_lo(jω)) + (b_arm + b̄) + (k_arm + k̄)/(jω)``, and since the
controller sets ``b̄ = -b_arm``, ``k̄ = -k_arm`` this is ``jω (I_arm + I_e^d + I_c·H_lo(jω))``;
``Re Z = -ω·I_c·Im H_lo(jω) < 0`` for ``I_c < 0``: negative damping.

``as_implemented=True`` replaces the analogue H_lo by what the controller runs: the digital
Butterworth at the control rate, fed by the IMU's sample-and-hold (a delay of half an IMU period
plus one control period). :func:`exotrial.sim.impedance.measure_impedance` measures Z on the
simulated rig by imposing a sinusoidal motion at the port.
"""

from __future__ import annotations

import cmath
import math
from dataclasses import dataclass

import numpy as np
from scipy import signal


@dataclass(frozen=True)
class Sampled:
    """The compensator as implemented: the digital filter at the control period, the IMU's
    sample-and-hold and one period of delay."""

    dt: float = 0.001
    imu_rate_hz: float = 200.0


def port_impedance(freqs_hz, I_c: float, I_arm: float = 0.185, I_e_d: float = 0.035,
                   cutoff_hz: float = 4.0, order: int = 4, *, as_implemented: bool = False,
                   sampled: Sampled = Sampled()) -> np.ndarray:
    """Complex Z_e^p(j2πf) in N·m·s/rad for each frequency in ``freqs_hz``; with
    ``as_implemented``, the compensator ``sampled`` as the loop runs it."""
    f = np.atleast_1d(np.asarray(freqs_hz, dtype=float))
    w = 2 * np.pi * f
    if as_implemented:
        dt = sampled.dt
        sos = signal.butter(order, cutoff_hz, fs=1.0 / dt, output="sos")
        _, H = signal.sosfreqz(sos, worN=f, fs=1.0 / dt)
        H = H * np.exp(-1j * w * (0.5 / sampled.imu_rate_hz + dt))
    else:
        b, a = signal.butter(order, 2 * np.pi * cutoff_hz, analog=True)
        _, H = signal.freqs(b, a, worN=w)
    return 1j * w * (I_arm + I_e_d + I_c * H)


def phase_deg(z: complex) -> float:
    return math.degrees(cmath.phase(z))
