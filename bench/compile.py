"""The first compile: what a new install waits for before its first trial (the worker's
warm-up on an empty kernel cache), in one process and split over two
(:mod:`exotrial.device.compile_ahead`), and the load from the cache every later worker does.

Each figure is a fresh interpreter with a fresh cache folder (``EXOTRIAL_CACHE_DIR``), as a
new machine has. Targets: the split compile well under the one-process one on two cores (the
helper's share, the real rig's path, is ~14 s of ~57 s here); the load <= 1 s.
Run: python bench/compile.py [repeats, default 1]
"""

from __future__ import annotations

import os
import subprocess
import sys
import tempfile

WARM = "from exotrial.device.fast_trial import warm; print(warm())"
ONE_PROCESS = ("import exotrial.device.compile_ahead as c; c.start = lambda: None; " + WARM)


def _seconds(code: str, cache: str) -> float:
    """``warm()``'s own figure in a fresh interpreter on the cache folder ``cache``."""
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True, env={**os.environ, "EXOTRIAL_CACHE_DIR": cache})
    return float(out.stdout.strip().splitlines()[-1])


def main(repeats: int = 1) -> None:
    print(f"cores: {len(os.sched_getaffinity(0))}")
    for name, code in (("one process", ONE_PROCESS), ("split over two processes", WARM)):
        for _ in range(repeats):
            with tempfile.TemporaryDirectory() as cache:
                first = _seconds(code, cache)
                load = _seconds(WARM, cache)
            print(f"first compile, {name}: {first:.1f} s; then a worker's load: {load:.2f} s")


if __name__ == "__main__":
    main(int(sys.argv[1]) if len(sys.argv) > 1 else 1)
