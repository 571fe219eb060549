"""Port impedance Z_e^p(jω) of the exoskeleton at the user's port P (§2.2.3, Figure 4).

Model: with perfect tracking of the admittance model, the user feels
``Z(jω) = jω (I_arm + I_e^d + I_c·H_lo(jω)) + (b_arm + b̄) + (k_arm + k̄)/(jω)``, and since the
controller sets ``b̄ = -b_arm``, ``k̄ = -k_arm`` this is ``jω (I_arm + I_e^d + I_c·H_lo(jω))``;
``Re Z = -ω·I_c·Im H_lo(jω) < 0`` for ``I_c < 0``: negative damping.

``as_implemented=True`` replaces the analogue H_lo by what the controller runs: the digital
Butterworth at the control rate, fed by the IMU's sample-and-hold (a delay of half an IMU period
plus one control period). :func:`measure_impedance` measures Z from the simulated rig by
imposing a sinusoidal motion at the port.
"""

from __future__ import annotations

import cmath
import math

import numpy as np
from scipy import signal

from ..sim.plant import Mechanics
from .controller import Controller
from .params import ControllerParams, DriveParams, LegParams


def port_impedance(freqs_hz, I_c: float, I_arm: float = 0.185, I_e_d: float = 0.035,
                   cutoff_hz: float = 4.0, order: int = 4, *, as_implemented: bool = False,
                   dt: float = 0.001, imu_rate_hz: float = 200.0) -> np.ndarray:
    """Complex Z_e^p(j2πf) in N·m·s/rad for each frequency in ``freqs_hz``."""
    f = np.atleast_1d(np.asarray(freqs_hz, dtype=float))
    w = 2 * np.pi * f
    if as_implemented:
        sos = signal.butter(order, cutoff_hz, fs=1.0 / dt, output="sos")
        _, H = signal.sosfreqz(sos, worN=f, fs=1.0 / dt)
        H = H * np.exp(-1j * w * (0.5 / imu_rate_hz + dt))
    else:
        b, a = signal.butter(order, 2 * np.pi * cutoff_hz, analog=True)
        _, H = signal.freqs(b, a, worN=w)
    return 1j * w * (I_arm + I_e_d + I_c * H)


def measure_impedance(freq_hz: float, I_c: float, drive: DriveParams | None = None,
                      params: ControllerParams | None = None, amplitude_rad: float = 0.1,
                      cycles: int = 6, settle_cycles: int = 3) -> tuple[complex, float]:
    """Impose θ_P = A sin(2πft) at the port of the simulated rig (noise-free sensors).

    Returns (Z measured by lock-in over whole cycles, tracking fidelity R² of θ vs θ_ref).
    """
    drive = drive or DriveParams()
    params = params or ControllerParams()
    dt = params.dt
    ctl = Controller(drive, params)
    ctl.I_c = I_c
    mech = Mechanics(drive, LegParams(), coupled=True)
    mech.port_imposed = True
    w = 2 * math.pi * freq_hz
    n_settle = round(settle_cycles / freq_hz / dt)
    n = round(cycles / freq_hz / dt)
    tau_p, vel, th, th_ref, ts = [], [], [], [], []
    for k in range(n_settle + n):
        t = k * dt
        mech.th_h, mech.om_h = amplitude_rad * math.sin(w * t), amplitude_rad * w * math.cos(w * t)
        tau = ctl.step(mech.th, mech.tau_s, mech.acc)
        mech.step(tau, 0.0, dt)
        if k >= n_settle:
            ts.append(t)
            tau_p.append(mech.tau_b)
            vel.append(mech.om)
            th.append(mech.th)
            th_ref.append(ctl.adm.theta)
    t = np.array(ts)
    ref = np.exp(-1j * w * t)
    Z = complex(np.dot(tau_p, ref) / np.dot(vel, ref))
    th, th_ref = np.array(th), np.array(th_ref)
    r2 = 1.0 - float(np.var(th - th_ref) / np.var(th))
    return Z, r2


def phase_deg(z: complex) -> float:
    return math.degrees(cmath.phase(z))
