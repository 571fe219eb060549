"""Start-up design of the LQ tracking gains, the Kalman observer gain and the compensator filter.

Done once per configuration with field libraries (scipy's discrete algebraic Riccati solver for
the LQR and the Kalman filter, scipy's Butterworth design); the 1 kHz step only uses the
resulting scalars. The LQR is what python-control's ``dlqr`` computes (it calls the same scipy
solver when slycot is absent); tests/test_controller.py holds the two equal. python-control is
not imported here: its import costs ~1.4 s (matplotlib among it) in every session. The session
side designs and hands the :class:`Design` to the worker process, which so never imports
scipy.signal (~0.8 s of its start-up).

Design model of the drive (Figure 3, drive side of the torque sensor S, rigid below 10 Hz as the
paper's second-order LTI fit, §2.2.1): ``J_d θ̈ + b_m θ̇ = u`` with ``u = τ_m + τ_s`` and
``J_d = J_m + J_p``. The LQ state adds the error integral ξ (eq. 1's third state).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .params import ControllerParams, DriveModel


@dataclass(frozen=True)
class Design:
    K: tuple[float, float, float]  # LQ gains on [θ, θ̇, ξ] errors
    A: tuple[float, float, float]  # observer model: a11 = 1, a12, a22 (θ, θ̇ transition)
    Bu: tuple[float, float]  # observer input vector for u = τ_m + τ_s
    M: tuple[float, float]  # current-estimator Kalman gain on the encoder innovation
    sos: tuple[tuple[float, ...], ...]  # Butterworth sections (b0 b1 b2 a0 a1 a2)
    J_d: float
    b_m: float
    closed_loop_poles_hz: tuple[float, ...]
    #: the sensors' cross-check low-pass (device/plausibility.py), 2nd-order Butterworth at
    #: CHECK_CUTOFF_HZ
    check_sos: tuple[tuple[float, ...], ...] = ()


CHECK_CUTOFF_HZ = 5.0  # the sensors' cross-check: the voluntary band (swings are 1-2 Hz)


def drive_model(J_d: float, b_m: float, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """ZOH discretisation of the 2-state drive model (θ, θ̇) with input u."""
    from scipy import signal
    A = np.array([[0.0, 1.0], [0.0, -b_m / J_d]])
    B = np.array([[0.0], [1.0 / J_d]])
    Ad, Bd, *_ = signal.cont2discrete((A, B, np.eye(2), np.zeros((2, 1))), dt, method="zoh")
    return Ad, Bd


def lq_problem(Ad: np.ndarray, Bd: np.ndarray, ctl: ControllerParams
               ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(A, B, Q, R) of the LQ tracking problem: the drive model with the error integral
    ξ[k+1] = ξ[k] + dt·θ[k], Bryson's rule on the acceptable errors and torque."""
    dt = ctl.dt
    A3 = np.zeros((3, 3))
    A3[:2, :2], A3[2, 0], A3[2, 2] = Ad, dt, 1.0
    B3 = np.vstack([Bd, [[0.0]]])
    Q = np.diag([ctl.lq_theta_max**-2, ctl.lq_omega_max**-2, ctl.lq_xi_max**-2])
    R = np.array([[ctl.lq_u_max**-2]])
    return A3, B3, Q, R


def dlqr(A: np.ndarray, B: np.ndarray, Q: np.ndarray, R: np.ndarray
         ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Discrete LQR: gain K, Riccati solution S and closed-loop poles, as python-control's
    ``dlqr``: ``K = (R + BᵀSB)⁻¹ BᵀSA``, S from the discrete algebraic Riccati equation."""
    from scipy import linalg

    S = linalg.solve_discrete_are(A, B, Q, R)
    K = np.linalg.solve(R + B.T @ S @ B, B.T @ S @ A)
    return K, S, np.linalg.eigvals(A - B @ K)


def design(drive: DriveModel, ctl: ControllerParams) -> Design:
    """Design LQ, Kalman and filter for a drive and the controller settings."""
    from scipy import linalg, signal

    J_d, b_m, dt = drive.J_m + drive.J_p, drive.b_m, ctl.dt
    Ad, Bd = drive_model(J_d, b_m, dt)
    K, _, poles = dlqr(*lq_problem(Ad, Bd, ctl))
    poles_hz = tuple(sorted(float(abs(np.log(p)) / dt / (2 * np.pi)) for p in poles))
    # Kalman: unmodelled torque as white acceleration noise; encoder quantisation noise
    G = np.array([[0.5 * dt * dt], [dt]])
    q_step = 2 * np.pi / drive.counts_per_rev
    Rn = np.array([[q_step**2 / 12.0]])
    Qn = (ctl.kf_acc_noise**2) * (G @ G.T)
    C = np.array([[1.0, 0.0]])
    P = linalg.solve_discrete_are(Ad.T, C.T, Qn, Rn)  # a-priori covariance
    M = P @ C.T / (C @ P @ C.T + Rn)
    sos = signal.butter(ctl.filter_order, ctl.cutoff_hz, btype="low", fs=1.0 / dt, output="sos")
    check = signal.butter(2, CHECK_CUTOFF_HZ, fs=1.0 / dt, output="sos")
    return Design(
        K=(float(K[0, 0]), float(K[0, 1]), float(K[0, 2])),
        A=(1.0, float(Ad[0, 1]), float(Ad[1, 1])),
        Bu=(float(Bd[0, 0]), float(Bd[1, 0])),
        M=(float(M[0, 0]), float(M[1, 0])),
        sos=tuple(tuple(float(x) for x in s) for s in sos),
        J_d=J_d,
        b_m=b_m,
        closed_loop_poles_hz=poles_hz,
        check_sos=tuple(tuple(float(x) for x in s) for s in check),
    )
