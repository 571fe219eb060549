"""Lab Streaming Layer, the session side's added cost (issue 43): a real-time session trial on
the simulated EMG rig (outlets on, the simulated amplifier in its own process recorded by an
inlet) against the same trial on the plain simulated rig, on this machine.

Prints, for each: the worker's period error (p50 / p99 / max, periods over 1.5 ms) and compute
per tick (p50 / p99), from the trial's own recorded timing; and the session's CPU time per
second of trial (this process: the ring's reader, the outlets' pushes, the recorder's thread),
and the EMG recorded (samples, the clock offset's uncertainty). Targets: the worker's figures
as bench/worker.py's today (period error p99 <= 100 us, compute p99 as without LSL); the
session side's added CPU well under one core (<= 20 % of a core; the simulated amplifier,
a process of its own, is not in it).
Run: LSLAPICFG=tests/lsl_api.cfg python bench/lsl.py [trial seconds, default 10]
"""

from __future__ import annotations

import os
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import yaml

ROOT = Path(__file__).resolve().parents[1]
os.environ.setdefault("LSLAPICFG", str(ROOT / "tests" / "lsl_api.cfg"))


def _protocol(folder: Path, seconds: float) -> Path:
    """The demo protocol, its first trial (the preferred-velocity one) ``seconds`` long."""
    p = yaml.safe_load((ROOT / "protocols" / "demo.yaml").read_text())
    p["preferred_velocity"].update(duration_s=seconds, discard_initial_s=1.0)
    p["task"]["countdown_s"] = p["task"]["rest_s"] = 0.0
    out = folder / "bench.yaml"
    out.write_text(yaml.safe_dump(p))
    return out


def run(rig: str, protocol: Path, folder: Path) -> dict:
    from exotrial.session.setup import new_session
    from exotrial.storage import read_trial

    runner = new_session(protocol, rig, "bench", folder / rig, seed=3, clock="realtime")
    try:
        runner.open_device()
        cpu0, wall0 = time.process_time(), time.perf_counter()
        result = runner.start_next()
        cpu, wall = time.process_time() - cpu0, time.perf_counter() - wall0
    finally:
        runner.close()
    tr = read_trial(result.path)
    per = tr.arrays["period"]
    err = np.abs(per - 1e-3) * 1e6
    out = {"outcome": str(result.outcome), "p50_us": np.percentile(err, 50),
           "p99_us": np.percentile(err, 99), "max_us": err.max(),
           "over_1.5ms": int((per > 1.5e-3).sum()), "compute_median_us":
           float(tr.attrs.get("compute_median_s", np.nan)) * 1e6,
           "compute_max_us": float(tr.attrs.get("compute_max_s", np.nan)) * 1e6,
           "session_cpu_per_s": cpu / max(tr.arrays["t"][-1], 1e-9), "wall_s": wall}
    for name, s in tr.streams.items():
        out[f"{name}_samples"] = len(s.t)
        out[f"{name}_offset_uncertainty_us"] = s.attrs["clock_offset_uncertainty_s"] * 1e6
    return out


def main() -> int:
    seconds = float(sys.argv[1]) if len(sys.argv) > 1 else 10.0
    with tempfile.TemporaryDirectory() as tmp:
        proto = _protocol(Path(tmp), seconds)
        rows = {rig: run(rig, proto, Path(tmp)) for rig in ("sim", "sim-emg")}
    for rig, r in rows.items():
        print(f"{rig:8s} " + "  ".join(f"{k} {v:.3g}" if isinstance(v, float) else f"{k} {v}"
                                       for k, v in r.items()))
    added = rows["sim-emg"]["session_cpu_per_s"] - rows["sim"]["session_cpu_per_s"]
    print(f"session side's added CPU with LSL: {100 * added:.1f} % of a core")
    return 0


if __name__ == "__main__":
    sys.exit(main())
