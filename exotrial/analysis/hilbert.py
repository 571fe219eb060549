"""Instantaneous swing frequency and amplitude (paper §2.3.3, Appendix B).

θ(t) is decomposed into intrinsic mode functions by empirical mode decomposition (the `emd`
package's sift), the swing mode is picked, and its analytic signal z = x + iy (eqs. 20-21, y the
Hilbert transform) gives the amplitude a(t) = |z| (eq. 22) and the frequency ω = dφ/dt (eqs.
23-24), reported as f_c = ω/2π in Hz.

Which IMF: the paper takes "the component with the lowest range of instantaneous frequency". The
signal is first odd-mirrored (point-symmetric about each end sample, so the joins do not jump) by
3 s at both ends, a standard remedy for the end effects of the sift's splines and of the Hilbert
transform. Of the IMFs that oscillate (at least 4 zero crossings, at least 0.25 Hz on average) we
take the one with the most energy in the window where the measure is taken (the transient
[0, t_c] for f_c_tr and A_c_tr): the lowest-frequency oscillatory mode of a swinging leg. The
slower IMFs of a sift are drifts and the amplitude envelope of the start-up, not swings; and in a
30 s catch trial the swing can move between IMFs as its frequency changes (mode mixing), so the
energy must be judged where it is used (our reading, written down here).
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass

import emd
import numpy as np
from scipy import signal

ANALYSIS_RATE_HZ = 100.0  # θ is low-passed and decimated to 100 Hz first: swing is < 5 Hz
MIN_SWING_HZ = 0.25  # slower "modes" in a 15 s trial are drifts and envelopes, not swings
PAD_S = 3.0  # odd-mirror extension at both ends before sifting (end effects of EMD/Hilbert)


@dataclass(frozen=True)
class SwingMode:
    t: np.ndarray  # s, at ANALYSIS_RATE_HZ
    f_c: np.ndarray  # instantaneous swing frequency, Hz
    A_c: np.ndarray  # instantaneous swing amplitude, rad
    imf_index: int


def analytic(x: np.ndarray, fs: float) -> tuple[np.ndarray, np.ndarray]:
    """(amplitude, frequency in Hz) of a mono-component signal, eqs. (20)-(24)."""
    z = signal.hilbert(x)  # eq. (21)
    a = np.abs(z)  # eq. (22)
    phi = np.unwrap(np.angle(z))  # eq. (23)
    f = np.gradient(phi) * fs / (2 * np.pi)  # eq. (24)
    return a, f


def decimate(t: np.ndarray, x: np.ndarray, fs: float) -> tuple[np.ndarray, np.ndarray, float]:
    q = max(1, round(fs / ANALYSIS_RATE_HZ))
    if q == 1:
        return t, x, fs
    xd = signal.decimate(x, q, ftype="fir", zero_phase=True)
    return t[::q][: len(xd)], xd, fs / q


def swing_mode(t: np.ndarray, theta: np.ndarray, fs: float,
               window: tuple[float, float] | None = None) -> SwingMode | None:
    """The swing IMF's instantaneous frequency and amplitude; None if θ does not oscillate.

    ``window`` (t0, t1): pick the IMF with the most energy there, where the measure will be
    taken (a swing that speeds up moves between IMFs of one sift: mode mixing)."""
    td, x, fsd = decimate(t, np.asarray(theta, dtype=float), fs)
    x = x - np.mean(x)
    if len(x) < 20 or np.std(x) < 1e-6:
        return None
    pad = min(len(x) - 1, round(PAD_S * fsd))
    # odd (point-symmetric) mirror about each end sample: no jump at the joins, tames end effects
    xp = np.concatenate((2 * x[0] - x[pad:0:-1], x, 2 * x[-1] - x[-2:-pad - 2:-1]))
    with warnings.catch_warnings():  # emd's own numpy 'where' warning, harmless here
        warnings.simplefilter("ignore", UserWarning)
        imfs_p = emd.sift.sift(xp, return_residual=False, verbose="CRITICAL")
    imfs = imfs_p[pad:pad + len(x)]
    sel = np.ones(len(x), bool) if window is None else (td >= window[0]) & (td <= window[1])
    if not sel.any():
        sel[:] = True
    rms = np.sqrt(np.mean(imfs[sel] ** 2, axis=0))
    duration = len(x) / fsd
    best = None
    for k in range(imfs.shape[1]):
        zc = np.count_nonzero(np.diff(np.signbit(imfs[:, k])))
        if zc >= 4 and zc / (2 * duration) >= MIN_SWING_HZ and (best is None or rms[k] > rms[best]):
            best = k
    if best is None:
        return None
    a, f = analytic(imfs_p[:, best], fsd)
    return SwingMode(td, f[pad:pad + len(x)], a[pad:pad + len(x)], best)
