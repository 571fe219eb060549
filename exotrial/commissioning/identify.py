"""`exotrial-rig identify`: excite the free arm, fit its model, write a new rig file.

The new rig file is the input rig file with ``I_arm``, ``b_arm`` and ``k_arm`` under ``drive:``
replaced (or added) and a comment block at the top saying where they came from, edited by
ruamel.yaml's round trip: every other field, comment and the file's layout are kept, whatever
the style of ``drive:`` (block, flow, empty or missing). The torque sensor sits between the
output drum and the arm, so the fit sees the arm alone (``J_p`` stays the data sheet's).
Coulomb friction is reported, not written: the controller does not cancel it.
"""

from __future__ import annotations

import datetime as _dt
import io
import os
from pathlib import Path

from ruamel.yaml import YAML
from ruamel.yaml.comments import CommentedMap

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
    body = edit_rig(text, {k: round(v[k], 5) for k in FITTED}, Path(rig_path).parent,
                    Path(out_path).parent)
    return "\n".join(head) + "\n" + body


def _yaml() -> YAML:
    y = YAML()  # round trip: comments, order, flow or block style and quotes kept
    y.preserve_quotes = True
    y.width = 4096  # never re-wrap a long line
    return y


def edit_rig(text: str, values: dict[str, float], old_dir: Path, new_dir: Path) -> str:
    """``values`` into the rig file's ``drive:`` mapping (whatever its style, created where
    missing or empty), each marked ``identified`` (an old value and its comment kept in the
    note), and relative ``can:`` paths re-pointed from ``new_dir``; every other line, comment
    and the layout as they were (ruamel.yaml's round trip)."""
    y = _yaml()
    doc = y.load(text)
    if doc is None:
        doc = CommentedMap()
    if not isinstance(doc, CommentedMap):
        raise ValueError("the rig file is not a YAML mapping: nothing to edit")
    drive = doc.get("drive")
    if drive is None:
        drive = doc["drive"] = CommentedMap()
    if not isinstance(drive, CommentedMap):
        raise ValueError(f"drive: is a {type(drive).__name__}, not a mapping: fix the rig file")
    for key, value in values.items():
        old = drive.get(key)
        drive[key] = value
        if not drive.fa.flow_style():
            _note(drive, key, "identified" if old is None else f"identified (was {old})")
    can = doc.get("can")
    if isinstance(can, CommentedMap):
        for key in ("eds", "commissioned"):
            p = can.get(key)
            if isinstance(p, str) and p and not os.path.isabs(p):
                can[key] = os.path.relpath((old_dir / p).resolve(), new_dir.resolve())
    out = io.StringIO()
    y.dump(doc, out)
    return out.getvalue()


def _note(mapping: CommentedMap, key: str, note: str) -> None:
    """An end-of-line ``# note`` on ``key``, before the comment it already has (kept)."""
    token = (mapping.ca.items.get(key) or [None] * 4)[2]
    if token is None:
        mapping.yaml_add_eol_comment(note, key)
    elif token.value.lstrip().startswith("#"):
        token.value = f"# {note}; {token.value.lstrip()[1:].lstrip()}"
    else:  # full-line comments below the key, none on its line
        token.value = f"  # {note}{token.value}"
