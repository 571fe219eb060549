"""CSV for spreadsheets: a folder per session with ``trials.csv`` (the trials table, every trial
of the session including those that could not be read), ``events.csv`` and one
``trial-*.csv`` per readable trial whose header names each channel with its unit (``theta [rad]``).
"""

from __future__ import annotations

import shutil
from pathlib import Path

import pandas as pd

from ..storage import RecordedSession
from .nwb import session_stem
from .timeline import TRIAL_COLUMNS, place, trial_events, trial_row


def header(name: str, unit: str) -> str:
    return f"{name} [{unit}]" if unit else name


def write(rs: RecordedSession, out: Path, on_trial=None, meta=None) -> Path:
    """Write ``<out>/sub-S_ses-X/`` (built beside it, then renamed into place)."""
    rs.read_all(on_trial)
    placed = {id(p.st): p for p in place(rs)}
    final = Path(out) / session_stem(rs)
    tmp = final.with_name(f".{final.name}.writing")
    shutil.rmtree(tmp, ignore_errors=True)
    tmp.mkdir(parents=True)
    rows, events = [], []
    for st in rs.trials:
        p = placed.get(id(st))
        row = trial_row(st, p)
        row.update(start_time=p.start_time if p else float("nan"),
                   stop_time=p.stop_time if p else float("nan"))
        rows.append(row)
        if p is None:
            continue
        events += trial_events(p)
        df = pd.DataFrame({header(k, p.trial.units.get(k, "")): v
                           for k, v in p.trial.arrays.items()})
        df.to_csv(tmp / (Path(st.file).stem + ".csv"), index=False)
    cols = ["start_time", "stop_time", *TRIAL_COLUMNS]
    pd.DataFrame(rows, columns=cols).to_csv(tmp / "trials.csv", index=False,
                                            float_format="%.17g")
    pd.DataFrame(events, columns=["time", "dt", "seq", "what", "value", "text"]).to_csv(
        tmp / "events.csv", index=False)
    tmp.replace(final)
    return final
