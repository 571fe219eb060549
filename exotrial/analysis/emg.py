"""Muscle activation from the recorded EMG (storage/streams.py): each muscle's envelope per
trial, normalised to the reference the protocol names, the flexor/extensor pair's
co-contraction index, and the per-trial activation the report sets against the negative
damping's work (docs/data.md, "EMG").

Envelope (the protocol's ``analysis.emg``; SENIAM's and Winter's defaults): band-pass 20-450 Hz,
full-wave rectified, low-pass 6 Hz, each a 4th-order zero-phase Butterworth. Co-contraction
index (Falconer & Winter 1985): ``CCI = 2 ∫ min(E_f, E_e) dt / ∫ (E_f + E_e) dt · 100 %`` of
the normalised envelopes (0: one muscle at a time, 100: both alike).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy import signal

from ..storage.streams import StreamRecord

NAN = math.nan
#: the per-trial columns (trials.csv): the pair's raw envelope statistics (the amplifier's
#: units), then the normalised activations and the index
EMG_COLUMNS = {"emg_flex_mean": "", "emg_flex_peak": "", "emg_ext_mean": "",
               "emg_ext_peak": "", "act_flex": "1", "act_ext": "1", "act": "1",
               "cci": "%"}
ENVELOPE_RATE_HZ = 100.0  # the kept envelope's rate (far above its 6 Hz)


def envelope(x: np.ndarray, fs: float, band: tuple[float, float] = (20.0, 450.0),
             lowpass_hz: float = 6.0) -> np.ndarray:
    """Band-passed, rectified, low-passed EMG (the module docstring)."""
    hi = min(band[1], 0.45 * fs)  # a stream slower than 1 kHz: its own Nyquist limits it
    if len(x) < 60:
        return np.abs(np.asarray(x, dtype=float))
    bp = signal.butter(2, (band[0], hi), btype="bandpass", fs=fs, output="sos")
    lp = signal.butter(2, lowpass_hz, fs=fs, output="sos")
    return signal.sosfiltfilt(lp, np.abs(signal.sosfiltfilt(bp, np.asarray(x, float))))


@dataclass(frozen=True)
class Pair:
    """The rig file's flexor/extensor pair (``lsl.cocontraction``)."""

    stream: str
    flexor: str
    extensor: str

    @classmethod
    def from_manifest(cls, manifest: dict) -> Pair | None:
        c = ((manifest.get("rig") or {}).get("lsl") or {}).get("cocontraction")
        return cls(c["stream"], c["flexor"], c["extensor"]) if c else None


@dataclass
class Envelopes:
    """A trial's pair's envelopes at :data:`ENVELOPE_RATE_HZ` (kept for normalising)."""

    t: np.ndarray
    flex: np.ndarray
    ext: np.ndarray


def trial_envelopes(streams: dict[str, StreamRecord], pair: Pair | None, settings: dict
                    ) -> Envelopes | None:
    """The pair's envelopes in one trial, or None (no pair, no such stream or channel)."""
    if pair is None or pair.stream not in streams:
        return None
    s = streams[pair.stream]
    if pair.flexor not in s.labels or pair.extensor not in s.labels or len(s.t) < 60:
        return None
    band = tuple(settings.get("band_hz", (20.0, 450.0)))
    lp = float(settings.get("lowpass_hz", 6.0))
    env = [envelope(s.channel(label), s.rate_hz, band, lp)
           for label in (pair.flexor, pair.extensor)]
    step = max(1, int(round(s.rate_hz / ENVELOPE_RATE_HZ)))
    return Envelopes(s.t[::step], env[0][::step], env[1][::step])


def raw_columns(env: Envelopes | None) -> dict:
    """The envelopes' mean and peak, in the amplifier's units."""
    if env is None:
        return dict.fromkeys(("emg_flex_mean", "emg_flex_peak", "emg_ext_mean",
                              "emg_ext_peak"), NAN)
    return {"emg_flex_mean": float(np.mean(env.flex)), "emg_flex_peak": float(np.max(env.flex)),
            "emg_ext_mean": float(np.mean(env.ext)), "emg_ext_peak": float(np.max(env.ext))}


def references(rows: list[dict], settings: dict) -> tuple[float, float]:
    """Each muscle's reference: the mean of the statistic over the complete trials of the
    condition the protocol names (1.0 each for ``none``; NaN where it has none)."""
    cond = settings.get("normalise_to", "BASELINE")
    if cond == "none":
        return 1.0, 1.0
    stat = settings.get("statistic", "peak")
    ref = [r for r in rows if r["condition"] == cond and r["outcome"] == "complete"]
    out = []
    for m in ("flex", "ext"):
        v = [r[f"emg_{m}_{stat}"] for r in ref if np.isfinite(r[f"emg_{m}_{stat}"])]
        out.append(float(np.mean(v)) if v else NAN)
    return out[0], out[1]


def cci(flex: np.ndarray, ext: np.ndarray, t: np.ndarray) -> float:
    """Falconer & Winter's co-contraction index, % (the module docstring)."""
    total = np.trapezoid(flex + ext, t)
    return float(200.0 * np.trapezoid(np.minimum(flex, ext), t) / total) if total > 0 else NAN


def normalised_columns(env: Envelopes | None, ref: tuple[float, float]) -> dict:
    """act_flex, act_ext (mean normalised envelope), act (their mean) and cci of one trial."""
    if env is None or not all(np.isfinite(ref)) or min(ref) <= 0:
        return {"act_flex": NAN, "act_ext": NAN, "act": NAN, "cci": NAN}
    f, e = env.flex / ref[0], env.ext / ref[1]
    af, ae = float(np.mean(f)), float(np.mean(e))
    return {"act_flex": af, "act_ext": ae, "act": (af + ae) / 2.0, "cci": cci(f, e, env.t)}


def add_activation(rows: list[dict], envs: list[Envelopes | None], settings: dict) -> None:
    """One session's rows (one subject) completed with the normalised columns."""
    ref = references(rows, settings)
    for row, env in zip(rows, envs, strict=True):
        row.update(normalised_columns(env, ref))
