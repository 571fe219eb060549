"""The simulated rig's EMG amplifier, a process of its own as a lab's amplifier app is: it hears
the simulated subject's muscle activations (the session's ``simtruth`` stream) and sends
two-channel surface EMG over LSL, each sample stamped with the time its activation was had.

The activation-to-EMG model is the inverse of Buchanan et al.'s (J Appl Biomech 20:367, 2004)
neural-activation relation ``a = (e^{A u} - 1) / (e^A - 1)`` with their shape factor ``A = -2``:
the EMG's amplitude ``u`` grows faster than the activation at low levels. The signal is
Gaussian noise band-limited to the surface EMG's 20-450 Hz (the motor units' summed action
potentials; De Luca 1997), its RMS ``u`` times the gain, plus the amplifier's own white noise.

``python -m exotrial.lsl.sim_emg --truth SOURCE_ID --parent PID`` (the session starts it).
"""

from __future__ import annotations

import argparse
import math
import os
import sys

import numpy as np
from scipy import signal

#: Buchanan et al. 2004's shape factor of the activation-EMG relation (their range -3..0)
SHAPE_A = -2.0
#: the simulated amplifier's channels: (label, muscle); flexor first
CHANNELS = (("BF", "biceps femoris (knee flexor)"), ("VL", "vastus lateralis (knee extensor)"))
EMG_BAND_HZ = (20.0, 450.0)


def emg_amplitude(a: np.ndarray) -> np.ndarray:
    """u from a: the inverse of a = (e^{A u} - 1) / (e^A - 1), both 0-1."""
    a = np.clip(a, 0.0, 1.0)
    return np.log1p(a * math.expm1(SHAPE_A)) / SHAPE_A


class Amplifier:
    """Activation (1 kHz) in, EMG (``rate_hz``) out, its noise filter's state kept between
    chunks so that the signal is continuous."""

    def __init__(self, rate_hz: float, gain_mV: float, noise_uV: float, seed: int):
        self.rate = rate_hz
        self.gain = gain_mV * 1e-3  # V
        self.noise = noise_uV * 1e-6
        self.rng = np.random.default_rng(seed)
        hi = min(EMG_BAND_HZ[1], 0.45 * rate_hz)
        self.sos = signal.butter(4, (EMG_BAND_HZ[0], hi), btype="bandpass", fs=rate_hz,
                                 output="sos")
        white = self.rng.standard_normal(int(rate_hz))
        self.scale = 1.0 / np.std(signal.sosfilt(self.sos, white))  # unit RMS after the band
        self.zi = np.zeros((len(CHANNELS), self.sos.shape[0], 2))

    def emg(self, stamps: np.ndarray, act: np.ndarray, in_rate: float) -> tuple:
        """(samples × 2 EMG in V, their stamps) for ``act`` (samples × 2: flexor, extensor)
        at ``in_rate`` stamped ``stamps``."""
        per = self.rate / in_rate
        n = int(round(len(stamps) * per))
        if n == 0:
            return np.empty((0, len(CHANNELS))), np.empty(0)
        t = stamps[0] + np.arange(n) / self.rate
        out = np.empty((n, len(CHANNELS)))
        for c in range(len(CHANNELS)):
            u = emg_amplitude(np.interp(t, stamps, act[:, c]))
            band, self.zi[c] = signal.sosfilt(self.sos, self.rng.standard_normal(n),
                                              zi=self.zi[c])
            out[:, c] = self.gain * u * band * self.scale + \
                self.noise * self.rng.standard_normal(n)
        return out, t


def _outlet(name: str, rate: float, session: str):
    import pylsl

    info = pylsl.StreamInfo(name, "EMG", len(CHANNELS), rate, pylsl.cf_float32,
                            f"{name}-{session}")
    desc = info.desc()
    desc.append_child_value("manufacturer", "exotrial (simulated)")
    chans = desc.append_child("channels")
    for label, muscle in CHANNELS:
        ch = chans.append_child("channel")
        ch.append_child_value("label", label)
        ch.append_child_value("unit", "V")
        ch.append_child_value("type", "EMG")
        ch.append_child_value("location", muscle)
    return pylsl.StreamOutlet(info, chunk_size=0, max_buffered=60)


def run(args: argparse.Namespace) -> int:
    import pylsl

    found = pylsl.resolve_byprop("source_id", args.truth, minimum=1, timeout=20.0)
    if not found:
        print(f"sim_emg: no stream with source_id {args.truth!r}", file=sys.stderr)
        return 1
    inlet = pylsl.StreamInlet(found[0], max_buflen=60)
    outlet = _outlet(args.name, args.rate, args.session)
    amp = Amplifier(args.rate, args.gain_mV, args.noise_uV, args.seed)
    print("sim_emg: streaming", flush=True)
    while os.getppid() == args.parent:
        data, stamps = inlet.pull_chunk(timeout=0.05, max_samples=4096)
        if not stamps:
            continue
        d = np.asarray(data, dtype=float)
        act = d[:, [1, 2]]  # simtruth: tau_mus, a_flex, a_ext
        out, t = amp.emg(np.asarray(stamps), act, found[0].nominal_srate())
        if len(t):
            outlet.push_chunk(np.ascontiguousarray(out, np.float32), t.tolist())
    return 0


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m exotrial.lsl.sim_emg")
    ap.add_argument("--truth", required=True, help="the simtruth stream's source_id")
    ap.add_argument("--parent", type=int, required=True, help="exit when this process ends")
    ap.add_argument("--name", default="exotrial-sim-emg")
    ap.add_argument("--session", default="")
    ap.add_argument("--rate", type=float, default=2000.0)
    ap.add_argument("--gain-mV", type=float, default=1.0)
    ap.add_argument("--noise-uV", type=float, default=5.0)
    ap.add_argument("--seed", type=int, default=0)
    return run(ap.parse_args(argv))


if __name__ == "__main__":
    sys.exit(main())
