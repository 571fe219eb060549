"""Sensor plausibility: the sensors check each other, every tick of a coupled trial.

Two comparisons, each through the same 5 Hz low-pass on both sides (the voluntary band; above
it the encoder's second difference is quantisation noise and the IMU's sample-and-hold lag
dominates):

* **IMU against encoder**: the IMU's angular acceleration (on the arm when coupled) against the
  encoder angle's second difference ``(θ_k - 2θ_{k-1} + θ_{k-2}) / T²``. A drifting or
  mis-scaled IMU feeds ``-I_c · a_f`` (§2.2.2) a push that no one asked for.
* **Torque sensor against the drive model**: the drive side of the sensor obeys the paper's
  identified model ``J_d θ̈ + b_m θ̇ = τ_m + τ_s`` (§2.2.1, the LQ design's model), so the
  sensor should read ``τ_s ≈ J_d θ̈ + b_m θ̇ - τ_m`` from the torque commanded and the motion
  measured. A sensor whose zero drifts feeds the admittance model (eq. 1) a torque the user
  never applied.

A disagreement beyond its bound that persists for ``plausible_for_s`` trips
``SENSOR_IMPLAUSIBLE``. The bounds and their reasoning are in :class:`SafetyLimits`; they sit
in the safety's state (:mod:`.safety`), and the check is the compiled ``cross_check`` of
:mod:`exotrial.kernel.checks`, the same on the real rig and in every simulation.
"""

from __future__ import annotations

import numpy as np

from ..control.controller import LowPass
from ..jit.layout import array
from ..kernel import checks as kc
from ..kernel.state import Check, Plaus, PlausLP


class Plausibility:
    """The two cross-checks of one trial, a named view over their compiled state (``p`` in
    kernel/state.py's layout, the four low-passes ``plp`` by :class:`PlausLP`; together
    :attr:`arrays`)."""

    __slots__ = ("p", "plp", "arrays")

    def __init__(self, J_d: float, b_m: float, dt: float, theta0: float,
                 sos: tuple[tuple[float, ...], ...]):
        """``sos``: the low-pass of both sides, ``Design.check_sos`` (a 2nd-order Butterworth at
        ``CHECK_CUTOFF_HZ``, designed with the controller)."""
        # θ_{k-2}, θ_{k-1} start at the trial's angle
        self.p = array(Plaus, P_DT=dt, P_JD=J_d, P_BM=b_m, P_TH2=theta0, P_TH1=theta0)
        self.plp = np.array([LowPass(sos).a for _ in PlausLP])
        self.arrays = Check(self.p, self.plp)  #: the bundle the compiled check takes

    def step(self, safety_state: np.ndarray, t: float, theta: float, acc: float, tau_s: float,
             tau_cmd: float) -> None:
        """This tick's readings and the command sent; a persistent disagreement trips the
        safety whose state is ``safety_state`` (:attr:`.Safety.f`, which holds the bounds)."""
        kc.cross_check(safety_state, self.arrays, float(t), float(theta), float(acc),
                       float(tau_s), float(tau_cmd))

    @property
    def imu_err(self) -> float:
        """This tick's low-passed IMU minus encoder acceleration, rad/s²."""
        return float(self.p[Plaus.P_IMU_ERR])

    @property
    def torque_err(self) -> float:
        """This tick's low-passed torque sensor minus drive model, N·m."""
        return float(self.p[Plaus.P_TQ_ERR])

    @property
    def peak_imu(self) -> float:
        """The largest low-passed IMU disagreement seen."""
        return float(self.p[Plaus.P_PEAK_IMU])

    @property
    def peak_torque(self) -> float:
        """The largest low-passed torque disagreement seen."""
        return float(self.p[Plaus.P_PEAK_TQ])

    @property
    def over(self) -> tuple[int, int]:
        """Consecutive ticks beyond the bound: IMU, torque."""
        return int(self.p[Plaus.P_OVER_IMU]), int(self.p[Plaus.P_OVER_TQ])
