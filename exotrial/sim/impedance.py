"""Port impedance measured on the simulated rig (§2.2.3).

The controller of :mod:`exotrial.control` drives the simulated plant while a sinusoidal motion
is imposed at the port P; the tests compare the result with the closed form
:func:`exotrial.control.impedance.port_impedance`.
"""

from __future__ import annotations

import math

import numpy as np

from ..control.controller import Controller
from ..control.params import ControllerParams, DriveModel, LegParams
from .plant import Mechanics
from .truth import PlantTruth


def measure_impedance(freq_hz: float, I_c: float, model: DriveModel | None = None,
                      params: ControllerParams | None = None, amplitude_rad: float = 0.1,
                      cycles: int = 6, settle_cycles: int = 3,
                      truth: PlantTruth | None = None) -> tuple[complex, float]:
    """Impose θ_P = A sin(2πft) at the port of the simulated rig (noise-free sensors).

    Returns (Z measured by lock-in over whole cycles, tracking fidelity R² of θ vs θ_ref).
    """
    model = model or DriveModel()
    truth = truth or PlantTruth.from_model(model)
    params = params or ControllerParams()
    dt = params.dt
    ctl = Controller(model, params)
    ctl.I_c = I_c
    mech = Mechanics(truth, LegParams(), coupled=True)
    mech.port_imposed = True
    w = 2 * math.pi * freq_hz
    n_settle = round(settle_cycles / freq_hz / dt)
    n = round(cycles / freq_hz / dt)
    tau_p: list[float] = []
    vel: list[float] = []
    th_list: list[float] = []
    ref_list: list[float] = []
    ts: list[float] = []
    for k in range(n_settle + n):
        t = k * dt
        mech.th_h, mech.om_h = amplitude_rad * math.sin(w * t), amplitude_rad * w * math.cos(w * t)
        tau = ctl.step(mech.th, mech.tau_s, mech.acc)
        mech.step(tau, 0.0, dt)
        if k >= n_settle:
            ts.append(t)
            tau_p.append(mech.tau_b)
            vel.append(mech.om)
            th_list.append(mech.th)
            ref_list.append(ctl.adm.theta)
    t_arr = np.array(ts)
    ref = np.exp(-1j * w * t_arr)
    Z = complex(np.dot(tau_p, ref) / np.dot(vel, ref))
    th, th_ref = np.array(th_list), np.array(ref_list)
    r2 = 1.0 - float(np.var(th - th_ref) / np.var(th))
    return Z, r2
