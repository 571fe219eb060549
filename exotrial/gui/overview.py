"""The session at a glance: t_c trial by trial, the calibration ramp, the session's values.

What the researcher watches between trials for learning, fatigue or a subject who stopped
trying (§3.1: t_c per trial and condition). Updated after each trial from the runner's results
and the manifest; nothing here is computed that the analysis computes differently: t_c is the
runner's (``taskmath.time_to_zero_error``), the values are the manifest's with their provenance.
"""

from __future__ import annotations

import numpy as np
import pyqtgraph as pg
from PySide6.QtWidgets import QHBoxLayout, QLabel, QVBoxLayout, QWidget

from ..device.trial import CH
from ..session.runner import SessionRunner
from ..trips import Outcome

#: one colour per condition (the live plots' palette)
CONDITION_COLORS = {"PREFERRED": "#9467bd", "UNCOUPLED": "#7f7f7f", "BASELINE": "#1f77b4",
                    "CALIBRATION": "#e8b04a", "ASSIST": "#2ca02c"}
DROPPED = (Outcome.ABORTED, Outcome.INCOMPLETE, Outcome.FAILED, Outcome.REFUSED,
           Outcome.SKIPPED)


class SessionOverview(QWidget):
    """t_c against trial number (colour: condition; triangle: catch trial; hollow: dropped),
    the calibration ramp (I_c against time, the report marked), Ω_ref and I_c with provenance."""

    def __init__(self, runner: SessionRunner) -> None:
        super().__init__()
        self.runner = runner
        self.points: list[dict] = []  # one per trial that ended, for the plot and the tests
        outer = QVBoxLayout(self)
        outer.setContentsMargins(0, 0, 0, 0)
        row = QHBoxLayout()
        outer.addLayout(row, 1)
        self.tc_plot = pg.PlotWidget()
        self.tc_plot.setLabel("bottom", "trial")
        self.tc_plot.setLabel("left", "t_c (s)")
        self.tc_plot.setTitle("t_c per trial")
        self.tc_plot.addLegend(offset=(-10, 10), labelTextSize="8pt")
        self.tc_plot.setMenuEnabled(False)
        n = len(runner.s.plans)
        self.tc_plot.setXRange(0.5, n + 0.5, padding=0)
        self.tc_plot.getAxis("bottom").setTicks([[(i, str(i)) for i in range(1, n + 1)]])
        self._scatter: dict[str, pg.ScatterPlotItem] = {}
        for cond, color in CONDITION_COLORS.items():
            item = pg.ScatterPlotItem(size=10, pen=pg.mkPen(color, width=2), name=cond)
            self.tc_plot.addItem(item)
            self._scatter[cond] = item
        row.addWidget(self.tc_plot, 3)
        self.cal_plot = pg.PlotWidget()
        self.cal_plot.setLabel("bottom", "t (s)")
        self.cal_plot.setLabel("left", "I_c (kg·m²)")
        self.cal_plot.setTitle("calibration")  # fits the plot at the window's minimum
        self.tc_plot.setMinimumWidth(200)
        self.cal_plot.setMinimumWidth(150)
        self.cal_plot.setMenuEnabled(False)
        self.cal_plot.getAxis("left").enableAutoSIPrefix(False)
        self.cal_curve = self.cal_plot.plot(pen=pg.mkPen("#e8b04a", width=2))
        self.cal_mark = pg.ScatterPlotItem(size=14, symbol="x", pen=pg.mkPen("#d62728", width=3))
        self.cal_plot.addItem(self.cal_mark)
        row.addWidget(self.cal_plot, 2)
        self.values = QLabel()
        self.values.setWordWrap(True)
        outer.addWidget(self.values)
        self.render_values()

    def trial_ended(self, result, data: np.ndarray) -> None:
        """Add the trial that just ended (its runner result and the samples the GUI holds)."""
        plan = result.plan
        self.points.append({"trial": plan.seq + 1, "t_c": result.t_c,
                            "condition": plan.condition.value, "catch": plan.catch is not None,
                            "dropped": result.outcome in DROPPED, "outcome": result.outcome,
                            "not_caught": (plan.task == "sprint" and result.t_c is None
                                           and result.outcome == Outcome.COMPLETE)})
        self._replot()
        if plan.condition.value == "CALIBRATION" and len(data):
            self.cal_curve.setData(data[:, CH["t"]], data[:, CH["I_c"]])
            if result.outcome == Outcome.COMPLETE:  # it ends at the report: mark where
                self.cal_mark.setData([data[-1, CH["t"]]], [data[-1, CH["I_c"]]])
        self.render_values()

    def _replot(self) -> None:
        for cond, item in self._scatter.items():
            spots = []
            for p in self.points:
                if p["condition"] != cond or p["t_c"] is None:
                    continue
                color = CONDITION_COLORS[cond]
                spots.append({"pos": (p["trial"], p["t_c"]), "symbol": "t" if p["catch"] else "o",
                              "brush": None if p["dropped"] else pg.mkBrush(color)})
            item.setData(spots)

    def render_values(self) -> None:
        """Ω_ref and the calibrated I_c as the manifest holds them, with where they came from."""
        values = self.runner.s.store.manifest.get("values", {})
        parts = []
        for name, unit in (("Omega_ref", "rad/s"), ("I_c_calibrated", "kg·m²")):
            v = values.get(name)
            if v is None:
                parts.append(f"<b>{name}:</b> not yet")
                continue
            source = ", ".join(f"trial {v[k] + 1}" if k == "trial" else f"{k} {_short(v[k])}"
                               for k in sorted(v) if k != "value")  # trials 1-based
            parts.append(f"<b>{name}:</b> {v['value']:.3f} {unit} <small>({source})</small>")
        missed = [p["trial"] for p in self.points if p.get("not_caught")]
        if missed:  # those trials do not measure agility
            parts.append(f"<b style='color:#ff7f0e'>target not caught:</b> trial"
                         f"{'s' * (len(missed) > 1)} {', '.join(map(str, missed))}")
        self.values.setText(" &nbsp; ".join(parts))


def _short(x) -> str:
    """A provenance value as an operator reads it: 7.6, not 7.6000000000000005."""
    return f"{x:.4g}" if isinstance(x, float) else str(x)
