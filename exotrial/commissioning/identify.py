"""`exotrial-rig identify`: excite the free arm, fit its model, write a new rig file.

The new rig file is the input rig file's text with ``I_arm``, ``b_arm`` and ``k_arm`` under
``drive:`` replaced (or added) and a comment block at the top saying where they came from;
every other line and comment is kept. The torque sensor sits between the output drum and the
arm, so the fit sees the arm alone (``J_p`` stays the data sheet's). Coulomb friction is
reported, not written: the controller does not cancel it.
"""

from __future__ import annotations

import datetime as _dt
import os
import re
from pathlib import Path

from ..device.rigfile import RigFile
from .excitation import PERIOD_S, multisine
from .fit import ArmFit

FITTED = ("I_arm", "b_arm", "k_arm")
ANGLE_SHARE = 0.35  # of the smaller soft angle limit: the multisine's predicted swing


def excitation(rig: RigFile, dt: float, torque_cap: float, periods: int, angle_min: float,
               angle_max: float):
    """The identification's multisine for this rig's model, sized to the limits."""
    d = rig.drive
    budget = ANGLE_SHARE * min(abs(angle_min), abs(angle_max))
    return multisine(dt, periods, torque_cap, budget, d.I_arm, d.b_arm, d.k_arm)


def fit_window(periods: int, dt: float) -> slice:
    """Whole periods after the first (the arm's transient settles in the first)."""
    n = round(PERIOD_S / dt)
    return slice(n, n * (1 + periods))


def new_rig_text(rig_path: Path, out_path: Path, fit: ArmFit, data_file: Path,
                 rig_name: str) -> str:
    """The input rig file with the identified values and their provenance."""
    text = Path(rig_path).read_text()
    v, ci = fit.values, fit.ci95
    stamp = _dt.datetime.now().astimezone().isoformat(timespec="seconds")
    head = ["# Identified by exotrial-rig identify",
            f"#   date: {stamp}", f"#   rig: {rig_name} ({rig_path})",
            f"#   data: {data_file}", f"#   VAF: {fit.vaf_percent:.2f} %",
            *[f"#   {k}: {v[k]:.5g} ± {ci[k]:.2g} (95 %)" for k in FITTED],
            f"#   Coulomb friction {v['coulomb']:.3g} ± {ci['coulomb']:.2g} N m (reported, "
            "not used by the controller); torque-sensor offset "
            f"{v['tau_offset']:+.3g} N m", ""]
    body = _set_drive(text, {k: round(v[k], 5) for k in FITTED})
    body = _move_eds(body, Path(rig_path).parent, Path(out_path).parent)
    return "\n".join(head) + "\n" + body


def _set_drive(text: str, values: dict[str, float]) -> str:
    """Replace or add ``key: value`` lines under the top-level ``drive:`` mapping."""
    lines = text.splitlines()
    start = next((i for i, ln in enumerate(lines) if re.match(r"drive:\s*(#.*)?$", ln)), None)
    if start is None:
        block = ["drive:"] + [f"  {k}: {v}  # identified" for k, v in values.items()]
        return "\n".join(lines + block) + "\n"
    end = next((i for i in range(start + 1, len(lines))
                if lines[i].strip() and not lines[i].startswith((" ", "\t", "#"))), len(lines))
    indent = next((re.match(r"\s+", lines[i]).group(0) for i in range(start + 1, end)
                   if lines[i].strip() and not lines[i].lstrip().startswith("#")), "  ")
    todo = dict(values)
    for i in range(start + 1, end):
        m = re.match(rf"{indent}(\w+):", lines[i])
        if m and m.group(1) in todo:
            lines[i] = f"{indent}{m.group(1)}: {todo.pop(m.group(1))}  # identified"
    lines[start + 1:start + 1] = [f"{indent}{k}: {v}  # identified" for k, v in todo.items()]
    return "\n".join(lines) + "\n"


def _move_eds(text: str, old_dir: Path, new_dir: Path) -> str:
    """A relative ``eds:`` path is relative to the rig file: keep it pointing at the EDS."""
    def fix(m: re.Match) -> str:
        p = m.group(2).strip().strip("'\"")
        if os.path.isabs(p):
            return m.group(0)
        moved = os.path.relpath((old_dir / p).resolve(), new_dir.resolve())
        return f"{m.group(1)}{moved}"
    return re.sub(r"^(\s+eds:\s*)([^#\n]+)", fix, text, flags=re.M)
