"""The paper's controller (Figure 3), one :meth:`Controller.step` per 1 ms tick.

Per tick, in order:

1. Kalman observer (current-estimator form) corrects (θ̂, θ̂̇) with the encoder angle.
2. Inertia compensator (§2.2.2): IMU angular acceleration through the Butterworth low-pass
   H_lo, torque ``tau_ic = -I_c · a_f``. I_c multiplies the filter *output*, so switching I_c
   (catch trials) changes the torque at once but never the filter state.
3. Admittance model, eqs. (1)-(7): ``tau_net = tau_s + tau_ic`` drives the predictor-corrector,
   giving the reference q_ref = [θ_r, θ̇_r, ξ_r].
4. LQ tracking with error integral: ``tau_cmd = J_d θ̈_r + b_m θ̇_r - K (q̂ - q_ref)``
   (reference feed-forward plus LQ feedback), saturated; a saturated or overridden command
   re-syncs the reference to the estimate (:meth:`Controller.resync`). The measured sensor
   torque is *not* fed forward to the motor: through the compliant cable (actuator and sensor
   non-collocated) that positive force feedback destabilises the ~100 Hz drive mode, the
   instability §2.1 warns of; the LQ loop rejects the user's torque on its own.
5. Observer prediction with the torque actually commanded.

Plain float arithmetic throughout: numpy's small-array overhead would be ~10x the work.
"""

from __future__ import annotations

from .admittance import AdmittanceModel
from .design import Design, design
from .params import ControllerParams, DriveModel


class LowPass:
    """Cascade of second-order sections (direct form II transposed), float arithmetic."""

    __slots__ = ("_sos", "_z1", "_z2")

    def __init__(self, sos: tuple[tuple[float, ...], ...]):
        self._sos = [tuple(s[i] / s[3] for i in (0, 1, 2, 4, 5)) for s in sos]
        self._z1 = [0.0] * len(sos)
        self._z2 = [0.0] * len(sos)

    def reset(self, x: float = 0.0) -> None:
        """Set the state to the steady state for a constant input x (no transient)."""
        for i, (b0, b1, b2, a1, a2) in enumerate(self._sos):
            y = x * (b0 + b1 + b2) / (1.0 + a1 + a2)
            self._z2[i] = b2 * x - a2 * y
            self._z1[i] = b1 * x - a1 * y + self._z2[i]
            x = y

    def step(self, x: float) -> float:
        z1, z2 = self._z1, self._z2
        for i, (b0, b1, b2, a1, a2) in enumerate(self._sos):
            y = b0 * x + z1[i]
            z1[i] = b1 * x - a1 * y + z2[i]
            z2[i] = b2 * x - a2 * y
            x = y
        return x


class Controller:
    """Admittance controller with emulated inertia compensation (paper §2.2, Figure 3)."""

    __slots__ = ("d", "T", "adm", "lp", "K1", "K2", "K3", "a12", "a22", "bu1", "bu2", "M1", "M2",
                 "J_d", "b_m", "tau_max", "th_pred", "om_pred", "theta_hat", "omega_hat",
                 "xi_hat", "a_f", "tau_ic", "tau_cmd", "I_c")

    def __init__(self, drive: DriveModel, params: ControllerParams, tau_max: float | None = None,
                 d: Design | None = None):
        self.d: Design = design(drive, params) if d is None else d  # d: designed elsewhere
        self.T = params.dt
        # virtual damping and stiffness cancel the arm's (§2.2.2): b̄ = -b_arm, k̄ = -k_arm
        self.adm = AdmittanceModel(params.dt, params.I_e_d, -drive.b_arm, -drive.k_arm)
        self.lp = LowPass(self.d.sos)
        self.K1, self.K2, self.K3 = self.d.K
        _, self.a12, self.a22 = self.d.A
        self.bu1, self.bu2 = self.d.Bu
        self.M1, self.M2 = self.d.M
        self.J_d, self.b_m = self.d.J_d, self.d.b_m
        self.tau_max = drive.torque_limit if tau_max is None else min(tau_max, drive.torque_limit)
        self.I_c = 0.0
        self.reset(0.0)

    def reset(self, theta: float, omega: float = 0.0, tau_s: float = 0.0) -> None:
        """Start from the measured state: reference, observer and filter all consistent."""
        self.adm.reset(theta, omega, tau_s)
        self.lp.reset(0.0)
        self.th_pred, self.om_pred = theta, omega
        self.theta_hat, self.omega_hat, self.xi_hat = theta, omega, 0.0
        self.a_f = self.tau_ic = self.tau_cmd = 0.0

    def resync(self) -> None:
        """Anti-windup: when the torque asked for cannot be given (saturation, a safety limit),
        restart the admittance reference from the estimated state so it cannot run away (the
        model is unstable on its own, §2.2.1) and nothing jumps when tracking resumes."""
        adm = self.adm
        adm.theta, adm.omega = self.theta_hat, self.omega_hat
        self.xi_hat = adm.xi

    def step(self, theta_meas: float | None, tau_s: float, acc: float) -> float:
        """One tick: encoder angle (rad), sensor torque (N·m), IMU acceleration (rad/s²).

        ``theta_meas`` None: no new angle this tick (a CAN answer came late); the observer
        then predicts only. Fed the previous angle instead, it would see the arm stop for a
        tick and the LQ loop answer that phantom with a full-scale torque spike."""
        th, om = self.correct(theta_meas)  # 1. observer correction
        # 2. inertia compensator, §2.2.2
        a_f = self.lp.step(acc)
        self.a_f = a_f
        tau_ic = -self.I_c * a_f
        self.tau_ic = tau_ic
        # 3. admittance model, eqs. (1)-(7)
        adm = self.adm
        f_ref = adm.step(tau_s + tau_ic)
        # 4. LQ tracking with error integral
        u = (self.J_d * f_ref + self.b_m * adm.omega
             - self.K1 * (th - adm.theta) - self.K2 * (om - adm.omega)
             - self.K3 * (self.xi_hat - adm.xi))
        tau = u
        lim = self.tau_max
        if tau > lim or tau < -lim:
            tau = lim if tau > 0 else -lim
            self.resync()
        self.tau_cmd = tau
        self.predict(tau, tau_s)  # 5. observer prediction with what was commanded
        return tau

    def correct(self, theta_meas: float | None) -> tuple[float, float]:
        """The Kalman observer's correction by this tick's angle (none without one)."""
        innov = 0.0 if theta_meas is None else theta_meas - self.th_pred
        th = self.th_pred + self.M1 * innov
        om = self.om_pred + self.M2 * innov
        self.xi_hat += 0.5 * self.T * (self.theta_hat + th)
        self.theta_hat, self.omega_hat = th, om
        return th, om

    def predict(self, tau: float, tau_s: float) -> None:
        """The observer's prediction for the next tick with the torque sent this tick."""
        ua = tau + tau_s
        th, om = self.theta_hat, self.omega_hat
        self.th_pred = th + self.a12 * om + self.bu1 * ua
        self.om_pred = self.a22 * om + self.bu2 * ua
