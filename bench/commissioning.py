"""Commissioning's run times (issue 14): the identification's excitation (target under 60 s),
its wall time on each simulated backend, the fit (target under 2 s), and the check's run.

Run: python bench/commissioning.py   (sim and can_sim, simulated time; --realtime adds can_sim
at the 1 kHz wall clock, ~60 s)
"""

from __future__ import annotations

import json
import sys
import tempfile
import time
from pathlib import Path

from exotrial.cli.rig import main as rig

ROOT = Path(__file__).resolve().parents[1]
TRUTH = "sim:\n  truth: {I_arm: 0.23, b_arm: 0.15, k_arm: 4.0}\n"


def timed(argv: list[str]) -> tuple[float, int]:
    t0 = time.perf_counter()
    code = rig(argv)
    return time.perf_counter() - t0, code


if __name__ == "__main__":
    runs = [("sim", []), ("can-sim", [])]
    if "--realtime" in sys.argv:
        runs.append(("can-sim", ["--realtime"]))
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        lines = []
        for base, extra in runs:
            rigfile = tmp / f"{base}-truth.yaml"
            rigfile.write_text((ROOT / "rigs" / f"{base}.yaml").read_text() + "\n" + TRUTH)
            label = base + (" (real time)" if extra else "")
            wall, code = timed(["check", "--rig", str(rigfile), "--out", str(tmp / "c")] + extra)
            lines.append(f"check {label}: {wall:.1f} s wall (6 s run), exit {code}")
            new = tmp / f"new-{base}-{len(lines)}.yaml"
            wall, code = timed(["identify", "--rig", str(rigfile), "--out", str(new),
                                "--data", str(tmp / "d")] + extra)
            report = sorted((tmp / "d").glob("identify-*.json"))[-1].read_text()


            r = json.loads(report)
            lines.append(f"identify {label}: excitation {r['excitation_s']:.1f} s (target < 60 s), "
                         f"{wall:.1f} s wall, fit {r['fit_s']:.2f} s (target < 2 s), VAF "
                         f"{r['fit']['vaf_percent']:.2f} %, I_arm "
                         f"{r['fit']['values']['I_arm']:.4f} (truth 0.23), exit {code}")
        print("\n".join(lines))
