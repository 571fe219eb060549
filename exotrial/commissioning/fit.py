"""Identification of the free arm from an excitation run (paper §2.2.1-2.2.2).

Model. With nobody on the rig the torque sensor (port S, between the output drum and the arm)
carries only the arm's own dynamics: ``-τ_s = I_arm θ̈ + b_arm θ̇ + k_arm sin θ + F_c tanh(θ̇/ω_c)
+ τ_0``, gravity as ``k_arm sin θ`` (not linearised: the fit holds at any swing), Coulomb friction
``F_c`` smoothed over ``ω_c`` = 0.05 rad/s (a sign function is undefined at rest), ``τ_0`` the
torque sensor's offset. Linear in the parameters: ordinary least squares (``scipy.linalg.lstsq``).

Signals. θ from the encoder; θ̇ and θ̈ as derivatives of θ after a zero-phase 4th-order 20 Hz
Butterworth (``sosfiltfilt``), and τ_s through the same filter, so the filter cancels from both
sides of the (linear) model. Offline, zero-phase differentiation is cleaner than the IMU's
200 Hz sample-and-hold (a 2.5 ms lag and 1.5 rad/s² noise, which would bias I_arm low).

Quality. VAF = 1 - var(residual)/var(-τ_s), %. 95 % confidence intervals from the least-squares
covariance, with the sample count reduced to the filter's independent samples (one per
1/(2·20 Hz)) so that the correlated residuals of filtered data do not shrink them.
The frequency response θ/(-τ_s) is read at the multisine's lines from whole periods.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import numpy as np
from scipy import linalg, signal

CUTOFF_HZ = 20.0
OMEGA_C = 0.05  # rad/s: the Coulomb term's smoothing
NAMES = ("I_arm", "b_arm", "k_arm", "coulomb", "tau_offset")
UNITS = {"I_arm": "kg m^2", "b_arm": "N m s/rad", "k_arm": "N m/rad", "coulomb": "N m",
         "tau_offset": "N m"}


@dataclass
class ArmFit:
    """The identified arm, with 95 % half-widths, VAF and the frequency response."""

    values: dict[str, float]
    ci95: dict[str, float]
    vaf_percent: float
    n_samples: int
    freqs_hz: list[float]
    frf_measured: list[complex]
    residual_rms: float

    def as_dict(self) -> dict:
        d = asdict(self)
        d["frf_measured"] = [[z.real, z.imag] for z in self.frf_measured]
        return d

    def model_frf(self, freqs_hz) -> np.ndarray:
        v = self.values
        w = 2 * np.pi * np.asarray(freqs_hz)
        return 1.0 / (-v["I_arm"] * w**2 + 1j * v["b_arm"] * w + v["k_arm"])


def derivatives(theta: np.ndarray, dt: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(θ, θ̇, θ̈) through the zero-phase low-pass."""
    sos = signal.butter(4, CUTOFF_HZ, fs=1.0 / dt, output="sos")
    th = signal.sosfiltfilt(sos, theta)
    om = np.gradient(th, dt)
    return th, om, np.gradient(om, dt)


def fit_arm(theta: np.ndarray, tau_s: np.ndarray, dt: float, freqs_hz: np.ndarray,
            period_s: float) -> ArmFit:
    """Fit the model above to a run's fit window (whole multisine periods)."""
    th, om, acc = derivatives(theta, dt)
    sos = signal.butter(4, CUTOFF_HZ, fs=1.0 / dt, output="sos")
    y = -signal.sosfiltfilt(sos, tau_s)
    edge = round(0.5 / dt)  # the filter's own start and end transients
    sl = slice(edge, len(y) - edge)
    X = np.column_stack([acc, om, np.sin(th), np.tanh(om / OMEGA_C), np.ones_like(th)])[sl]
    p, *_ = linalg.lstsq(X, y[sl])
    res = y[sl] - X @ p
    n, q = len(res), 1.0 / (2 * CUTOFF_HZ * dt)  # q samples per independent sample
    sigma2 = float(res @ res) / (n - len(p))
    cov = sigma2 * linalg.inv(X.T @ X) * q
    half = 1.96 * np.sqrt(np.diag(cov))
    vaf = 100.0 * (1.0 - float(np.var(res) / np.var(y[sl])))
    f, G = frequency_response(theta, -tau_s, dt, freqs_hz, period_s)
    return ArmFit(dict(zip(NAMES, map(float, p), strict=True)),
                  dict(zip(NAMES, map(float, half), strict=True)), vaf, n, list(map(float, f)),
                  list(G), float(math.sqrt(sigma2)))


def frequency_response(theta: np.ndarray, u: np.ndarray, dt: float, freqs_hz: np.ndarray,
                       period_s: float) -> tuple[np.ndarray, np.ndarray]:
    """θ/u at the excited lines, from the whole periods in the record (leakage-free)."""
    per = round(period_s / dt)
    m = (len(theta) // per) * per
    th, uu = theta[:m] - np.mean(theta[:m]), u[:m] - np.mean(u[:m])
    bins = np.round(np.asarray(freqs_hz) * m * dt).astype(int)
    TH, U = np.fft.rfft(th)[bins], np.fft.rfft(uu)[bins]
    return np.asarray(freqs_hz), TH / U


def plot_frf(fit: ArmFit, path, prior: dict | None = None) -> None:
    """Bode plot of the measured response against the fitted model (and the rig file's)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    f = np.asarray(fit.freqs_hz)
    G = np.asarray(fit.frf_measured)
    fine = np.geomspace(f.min(), f.max(), 400)
    fig, (a1, a2) = plt.subplots(2, 1, figsize=(7, 6), sharex=True)
    a1.loglog(f, np.abs(G), "o", label="measured")
    a1.loglog(fine, np.abs(fit.model_frf(fine)), "-", label=f"fitted (VAF {fit.vaf_percent:.1f} %)")
    a2.semilogx(f, np.degrees(np.angle(G)), "o")
    a2.semilogx(fine, np.degrees(np.angle(fit.model_frf(fine))), "-")
    if prior:
        w = 2 * np.pi * fine
        Gp = 1.0 / (-prior["I_arm"] * w**2 + 1j * prior["b_arm"] * w + prior["k_arm"])
        a1.loglog(fine, np.abs(Gp), "--", label="rig file before")
        a2.semilogx(fine, np.degrees(np.angle(Gp)), "--")
    a1.set_ylabel("|θ / τ| (rad/(N m))")
    a2.set_ylabel("phase (deg)")
    a2.set_xlabel("frequency (Hz)")
    a1.legend()
    a1.set_title("Free arm: θ / (−τ_s)")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
