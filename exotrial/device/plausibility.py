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
``SENSOR_IMPLAUSIBLE``. The bounds and their reasoning are in :class:`SafetyLimits`.
"""

from __future__ import annotations

from ..control.controller import LowPass
from .safety import SafetyLimits


class Plausibility:
    """The two cross-checks of one trial; :meth:`step` once per tick, in tick order."""

    __slots__ = ("lim", "dt", "J_d", "b_m", "_lp", "_th", "_prev", "_over", "peak_imu",
                 "peak_torque", "imu_err", "torque_err")

    def __init__(self, limits: SafetyLimits, J_d: float, b_m: float, dt: float, theta0: float,
                 sos: tuple[tuple[float, ...], ...]):
        """``sos``: the low-pass of both sides, ``Design.check_sos`` (a 2nd-order Butterworth at
        ``CHECK_CUTOFF_HZ``, designed with the controller)."""
        self.lim, self.dt = limits, dt
        self.J_d, self.b_m = J_d, b_m
        self._lp = [LowPass(sos) for _ in range(4)]  # IMU, encoder, sensor, model
        self._th = [theta0, theta0]  # θ_{k-2}, θ_{k-1}
        self._prev = (0.0, 0.0)  # last tick's sensor torque and command
        self._over = [0, 0]  # consecutive ticks beyond the bound: IMU, torque
        self.peak_imu = self.peak_torque = 0.0  # largest low-passed disagreements seen
        self.imu_err = self.torque_err = 0.0

    def step(self, theta: float, acc: float, tau_s: float, tau_cmd: float) -> str:
        """This tick's readings and the command sent; a non-empty string names a persistent
        disagreement (the caller trips)."""
        dt, (th2, th1) = self.dt, self._th
        self._th = [th1, theta]
        d2 = (theta - 2.0 * th1 + th2) / (dt * dt)  # acceleration at the previous tick
        d1 = (theta - th2) / (2.0 * dt)
        tau_s_prev, tau_cmd_prev = self._prev
        self._prev = (tau_s, tau_cmd)
        lp_imu, lp_enc, lp_sen, lp_mod = self._lp
        a_enc = lp_enc.step(d2)
        self.imu_err = lp_imu.step(acc) - a_enc
        self.torque_err = lp_sen.step(tau_s_prev) - lp_mod.step(
            self.J_d * d2 + self.b_m * d1 - tau_cmd_prev)
        self.peak_imu = max(self.peak_imu, abs(self.imu_err))
        self.peak_torque = max(self.peak_torque, abs(self.torque_err))
        lim, n = self.lim, self.lim.plausible_for_s / dt
        self._over[0] = self._over[0] + 1 if abs(self.imu_err) > lim.imu_disagree_max else 0
        self._over[1] = (self._over[1] + 1 if abs(self.torque_err) > lim.torque_disagree_max
                         else 0)
        if self._over[0] >= n:
            return (f"IMU {self.imu_err + a_enc:+.1f} rad/s² against the encoder's "
                    f"{a_enc:+.1f} for {self._over[0] * dt * 1e3:.0f} ms")
        if self._over[1] >= n:
            return (f"torque sensor {self.torque_err:+.2f} N·m off the drive model's prediction "
                    f"for {self._over[1] * dt * 1e3:.0f} ms")
        return ""
