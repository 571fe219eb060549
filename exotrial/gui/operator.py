"""The operator window: schedule, live plots, session overview, rig status, controls, banner.

A view over :class:`SessionRunner`: every control calls a runner action and is enabled only
when ``runner.check(action)`` allows it (the reason is in the tooltip otherwise). Plots are fed
from the bridge's sample buffer at the frame rate, every sample, decimated by pyqtgraph's
peak mode (each pixel column its samples' min and max: no spike is lost to the display).
Between trials the status panel shows the rig as the worker's idle loop reports it. One dark
theme for every panel (pyqtgraph's black plots, and the lists and labels beside them), see
``THEME``.

Frame timing (as PsychoPy counts dropped frames): the subject display's own frames while a trial
runs, by their buffer swaps where OpenGL is there (subject_view.py), summarised into the trial's
HDF5 attributes (``frames``, ``frame_interval_*``, ``frames_dropped``: intervals over 1.5
refresh periods, ``refresh_hz``, ``frame_timing``), written for every trial.
"""

from __future__ import annotations

import html
from typing import Any

import numpy as np
import pyqtgraph as pg
from PySide6.QtCore import Qt, QTimer
from PySide6.QtGui import QColor, QKeySequence, QShortcut
from PySide6.QtWidgets import (
    QGraphicsItem,
    QGridLayout,
    QLabel,
    QLineEdit,
    QListWidget,
    QListWidgetItem,
    QMainWindow,
    QPushButton,
    QSplitter,
    QVBoxLayout,
    QWidget,
)

from ..device.clock import LATE_FACTOR
from ..device.trial import CH
from ..session.events import RunnerEvent
from ..session.runner import State
from ..session.states import Action
from ..trips import Outcome
from .bridge import RunnerBridge
from .overview import SessionOverview
from .subject_view import GLSubjectView, SubjectView

PLOTS = (("theta", "θ (rad)", (-1.6, 1.6)), ("Omega_h", "Ω_h (rad/s)", (0, 6)),
         ("e_x", "e_x (rad)", (-4, 4)), ("I_c", "I_c (kg·m²)", (-0.25, 0.05)),
         ("tau", "τ_s, τ_cmd (N·m)", (-20, 20)))  # fixed ranges: static axes redraw cheaply
PLOT_RANGE_S = 15.0  # the plots' time axis until a trial sets its own
#: the operator's plots take turns: each frame redraws one of them (each at 12 fps, as fast as
#: a person reads a trace), the subject display every frame. Measured offscreen (bench/gui.py,
#: 2026-12-17): redrawing all five in one frame cost 11 ms median, 22 ms p99 (the view
#: repaints their union); one, ~1.5 ms, since only its own rectangle repaints
PLOTS_PER_FRAME = 1
#: action, button text with its Alt mnemonic (an operator's hands stay on the keyboard)
CONTROLS = (("start_next", "&Start next"), ("pause", "&Pause"), ("resume", "Res&ume"),
            ("abort", "&Abort trial"), ("repeat", "Re&peat trial"), ("skip", "S&kip"),
            ("reset", "&Reset after fault"), ("mark_difficulty", "Subject reports &difficulty"))
STATE_COLORS = {"pending": "#888", "running": "#1f77b4", Outcome.COMPLETE: "#2ca02c",
                Outcome.ABORTED: "#d62728", Outcome.INCOMPLETE: "#ff7f0e",
                Outcome.SKIPPED: "#aaa"}
#: the whole window in pyqtgraph's dark palette, so lists and labels match the plots
THEME = ("QWidget{background:#101010;color:#dddddd}QListWidget{background:#181818;"
         "border:1px solid #333}QLineEdit{background:#181818;border:1px solid #444}"
         "QPushButton{background:#2a2a2a;border:1px solid #555;padding:5px}"
         "QPushButton:disabled{color:#666}QToolTip{color:#111;background:#ffffe0}")


#: the panels' minimum sizes, px: at 1280 x 720 every panel is whole (tests/test_xvfb.py)
#: (one 1280 px screen: the operator window gets 846 px beside the subject display's third)
SCHEDULE_MIN_W, SIDE_MIN_W, SIDE_MAX_W = 150, 300, 420
PLOTS_MIN_W, PLOTS_MIN_H, OVERVIEW_MIN_H = 360, 330, 150


def _eliding_list(min_width: int, wrap: bool = False) -> QListWidget:
    """A list whose lines never run off its edge: elided at the right with the whole line
    as tooltip (the schedule), or wrapped (the log); no sideways scrolling."""
    lst = QListWidget()
    lst.setMinimumWidth(min_width)
    lst.setHorizontalScrollBarPolicy(Qt.ScrollBarPolicy.ScrollBarAlwaysOff)
    lst.setTextElideMode(Qt.TextElideMode.ElideRight)
    lst.setWordWrap(wrap)
    lst.setUniformItemSizes(not wrap)
    return lst


class OperatorWindow(QMainWindow):
    def __init__(self, bridge: RunnerBridge, subject: SubjectView | GLSubjectView):
        super().__init__()
        self.bridge, self.runner, self.subject = bridge, bridge.runner, subject
        self.setWindowTitle(f"exotrial — operator — {self.runner.s.store.manifest['subject']}")
        self.resize(1280, 800)
        self.trial_state: dict[int, str] = {}
        self._frame = 0
        self.t_c: dict[int, float | None] = {}
        self.status: dict[str, Any] = {"backend": self.runner.worker_config.backend,
                                          "clock": self.runner.clock}
        self.summary: dict[int, str] = {}  # one line per ended trial: t_c, max Ω_h, fault
        self._was_busy = False
        self._refresh_hz = subject.refresh_hz()
        self.runner.trial_extras.append(self.frame_stats)
        self.setStyleSheet(THEME)
        root = QWidget()
        self.setCentralWidget(root)
        outer = QVBoxLayout(root)
        self.banner = QLabel("")
        self.banner.setStyleSheet("background:#b00020;color:white;font-weight:bold;padding:6px")
        self.banner.hide()
        outer.addWidget(self.banner)
        body = QSplitter(Qt.Orientation.Horizontal)  # the operator can move the borders
        body.setChildrenCollapsible(False)
        outer.addWidget(body, 1)
        self.schedule = _eliding_list(SCHEDULE_MIN_W)
        body.addWidget(self.schedule)
        self.plots = self._make_plots()
        self.plots.setMinimumSize(PLOTS_MIN_W, PLOTS_MIN_H)
        self.overview = SessionOverview(self.runner)
        self.overview.setMinimumSize(PLOTS_MIN_W, OVERVIEW_MIN_H)
        middle = QSplitter(Qt.Orientation.Vertical)
        middle.setChildrenCollapsible(False)
        middle.addWidget(self.plots)
        middle.addWidget(self.overview)
        middle.setStretchFactor(0, 3)
        middle.setStretchFactor(1, 1)
        body.addWidget(middle)
        self.side = QWidget()
        self.side.setLayout(self._make_side())
        self.side.setMinimumWidth(SIDE_MIN_W)
        self.side.setMaximumWidth(SIDE_MAX_W)
        body.addWidget(self.side)
        for i, stretch in enumerate((2, 7, 3)):  # the plots get the space
            body.setStretchFactor(i, stretch)
        body.setSizes([260, 700, 320])  # at 1280 px; a wider window: the stretch above
        #: the panels an operator must see whole, by name (the screenshot tests check them)
        self.panels: dict[str, QWidget] = {"schedule": self.schedule, "plots": self.plots,
                                           "overview": self.overview, "side": self.side}
        self._fill_schedule()
        self._render_status()
        bridge.happened.connect(self.on_event)
        self.timer = QTimer(self)
        self.timer.timeout.connect(self.refresh)
        self.timer.start(16)  # ~60 fps
        self.update_controls()

    # ---- construction -------------------------------------------------------------------
    def _make_plots(self) -> pg.GraphicsLayoutWidget:
        glw = pg.GraphicsLayoutWidget()
        self.curves = {}
        self.plot_items = []
        for i, (key, label, yr) in enumerate(PLOTS):
            plot = glw.addPlot(row=i, col=0)
            plot.setLabel("left", label)
            plot.getAxis("left").enableAutoSIPrefix(False)  # the unit is in the label
            plot.enableAutoRange(False)
            plot.setYRange(*yr, padding=0)
            plot.setXRange(0, PLOT_RANGE_S, padding=0)
            self.plot_items.append(plot)
            plot.showGrid(x=True, y=False, alpha=0.25)
            plot.setMenuEnabled(False)
            plot.hideButtons()
            for name in ("left", "bottom"):  # static axes: repainted from a cached pixmap
                plot.getAxis(name).setCacheMode(QGraphicsItem.CacheMode.DeviceCoordinateCache)
            if key == "tau":
                legend = plot.addLegend(offset=(-10, 2), labelTextSize="8pt")
                self.curves["tau_s"] = plot.plot(pen=pg.mkPen("#ff7f0e", width=1),
                                                 skipFiniteCheck=True, name="τ_s (sensor)")
                self.curves["tau_cmd"] = plot.plot(pen=pg.mkPen("#1f77b4", width=1),
                                                   skipFiniteCheck=True, name="τ_cmd")
                legend.setColumnCount(2)
                plot.setLabel("bottom", "t (s)")
            else:
                self.curves[key] = plot.plot(pen=pg.mkPen("#1f77b4", width=1),
                                             skipFiniteCheck=True)
            if key == "Omega_h":
                # Ω_ref in the target cursor's colour: visible on the dark plot background
                dash = Qt.PenStyle.DashLine
                self.ref_line = plot.addLine(y=0, pen=pg.mkPen("#e8b04a", style=dash))
        return glw

    def _make_side(self) -> QVBoxLayout:
        side = QVBoxLayout()
        self.status_label = QLabel()
        self.status_label.setTextFormat(Qt.TextFormat.RichText)
        self.status_label.setWordWrap(True)
        side.addWidget(self.status_label)
        grid = QGridLayout()
        self.buttons: dict[str, QPushButton] = {}
        for i, (action, text) in enumerate(CONTROLS):
            b = QPushButton(text)
            b.clicked.connect(lambda _=False, a=action: self.act(a))
            grid.addWidget(b, i // 2, i % 2)
            self.buttons[action] = b
        side.addLayout(grid)
        self.stop_button = QPushButton("STOP  (Esc)")
        self.stop_button.setMinimumHeight(80)
        self.stop_button.setStyleSheet("background:#d00000;color:white;font-size:20px;"
                                       "font-weight:bold")
        self.stop_button.clicked.connect(lambda: self.act("stop"))
        side.addWidget(self.stop_button)
        for key in ("Escape", "Pause"):  # work whatever has focus in the application
            sc = QShortcut(QKeySequence(key), self)
            sc.setContext(Qt.ShortcutContext.ApplicationShortcut)
            sc.activated.connect(lambda: self.act("stop"))
        self.note_edit = QLineEdit()
        self.note_edit.setPlaceholderText("note for the session record, Enter to add")
        self.note_edit.returnPressed.connect(self.add_note)
        side.addWidget(self.note_edit)
        self.log = _eliding_list(0, wrap=True)
        side.addWidget(self.log, 1)
        return side

    def _fill_schedule(self) -> None:
        done = {t["seq"]: t["outcome"] for t in self.runner.s.store.manifest["trials"]}
        for plan in self.runner.s.plans:
            self.trial_state[plan.seq] = done.get(plan.seq, "pending")
            self.schedule.addItem(QListWidgetItem())
        self._render_schedule()

    def _render_schedule(self) -> None:
        for plan in self.runner.s.plans:
            state = self.trial_state[plan.seq]
            catch = f" [catch {plan.catch.value}]" if plan.catch else ""
            tc = self.t_c.get(plan.seq)
            tc_txt = f"  t_c={tc:.2f} s" if tc is not None else ""
            item = self.schedule.item(plan.seq)
            summary = self.summary.get(plan.seq, tc_txt)
            item.setText(f"{plan.seq + 1:>2}. {plan.label}{catch}  — {state}{summary}")
            item.setToolTip(item.text())
            item.setForeground(QColor(STATE_COLORS.get(state, "#000")))

    # ---- actions --------------------------------------------------------------------------
    def act(self, action: str) -> None:
        reason = self.runner.check(action)
        if reason:
            self.runner.log_refused(action, reason)  # the log's record reaches the list
            return
        if action == "start_next":
            self.bridge.start_next()
        else:
            self.runner.do(Action(action))
        self.update_controls()

    def add_note(self) -> None:
        text = self.note_edit.text().strip()
        if text:
            self.runner.note(text)  # logged with its time; the record reaches the list
            self.note_edit.clear()

    def panel_geometry(self) -> dict:
        """Each panel's place and size in the window against its minimum, and whether it is
        shown: what a screenshot test checks (every panel whole, at least its minimum)."""
        out: dict[str, Any] = {"window": [self.width(), self.height()]}
        screen = self.screen()
        if screen is not None:
            out["screen"] = list(screen.geometry().size().toTuple())
        for name, w in self.panels.items():
            at = w.mapTo(self, w.rect().topLeft())
            hint = w.minimumSizeHint()
            out[name] = {"x": at.x(), "y": at.y(), "w": w.width(), "h": w.height(),
                         "min_w": max(w.minimumWidth(), hint.width()),
                         "min_h": max(w.minimumHeight(), hint.height()),
                         "visible": w.isVisible()}
        return out

    def log_line(self, text: str) -> None:
        self.log.insertItem(0, text)
        self.log.item(0).setToolTip(text)

    def update_controls(self) -> None:
        for action, b in self.buttons.items():
            reason = self.runner.check(action)
            if action == "start_next" and self.bridge.busy:
                reason = "a trial is running"
            b.setEnabled(reason is None)
            b.setToolTip(reason or "")
        self.stop_button.setEnabled(self.runner.check("stop") is None)

    # ---- events from the runner (queued from its thread) ----------------------------------
    def on_event(self, what: str, info: dict) -> None:
        r = self.runner
        if what in (RunnerEvent.STATUS, RunnerEvent.DEVICE):  # 50 Hz from the worker: kept
            self.status.update(info)
            return
        if what == RunnerEvent.LOG:  # the session log's own words (bridge.WINDOW_SHOWN)
            self.log_line(info["message"])
            return
        if what == RunnerEvent.TRIAL_STARTED:
            self.trial_state[info["seq"]] = "running"
            for plot in self.plot_items:  # the trial's whole time axis, fixed
                plot.setXRange(0, r.s.plans[info["seq"]].duration_s, padding=0)
        elif what == RunnerEvent.TRIAL_ENDED:
            res = r.results[-1] if r.results else None
            if res is not None:
                self.trial_state[res.plan.seq] = res.outcome
                self.t_c[res.plan.seq] = res.t_c
                data = self.bridge.snapshot()
                self.summary[res.plan.seq] = trial_summary(res, data)
                self.overview.trial_ended(res, data)
            self.subject.show_message("Stopped" if r.state is State.FAULT else "Rest")
        elif what == RunnerEvent.SKIPPED:
            self.trial_state[info["seq"]] = Outcome.SKIPPED
        elif what in (RunnerEvent.FAULT, RunnerEvent.ERROR):
            self.banner.setText(f"FAULT: {info.get('reason')} — torque is off; data recorded so "
                                "far is saved. Press 'Reset after fault' to continue.")
            self.banner.show()
            self.subject.show_message("Stopped")
        elif what == RunnerEvent.STATE and info["new"] == "READY":
            self.banner.hide()
        elif what == RunnerEvent.COUNTDOWN:
            self.subject.show_message(f"{int(info['left_s']) + 1}")
        elif what == RunnerEvent.TARE:
            self.subject.show_message("Keep still")
        self._render_schedule()
        self.update_controls()

    # ---- frame ----------------------------------------------------------------------------
    def frame_stats(self) -> dict:
        """This trial's frame timing of the subject display, for its HDF5 attributes (the
        runner asks at its end, from its trial thread; every attribute, ``frames`` 0 when
        none was drawn). Nothing of Qt is called here: the screen's refresh rate is the one
        the GUI thread last read (a widget's ``screen()`` from another thread is not safe,
        and a GUI test under load had died in the event loop while a trial ended)."""
        return self.subject.frame_clock.stats(self._refresh_hz, self.subject.timing_source)

    def _count_frame(self) -> None:
        """The subject display times its frames while a trial runs (subject_view.FrameClock),
        and draws one every frame then, whether or not it changed (as a display flips every
        refresh: a still "Keep still" is frames too, not one frame of a second and a half)."""
        recording = self.bridge.busy and self.runner.state is State.RUNNING
        self._refresh_hz = self.subject.refresh_hz()  # here, in the GUI thread
        self.subject.frame_clock.recording = recording
        if recording:
            self.subject.update()

    def refresh(self) -> None:
        self._count_frame()
        busy = self.bridge.busy
        if busy != self._was_busy:  # the trial thread ended after its last event: Start
            self._was_busy = busy   # next comes back now, not at the next event
            self.update_controls()
        data = self.bridge.snapshot()
        if len(data):
            first = self._frame * PLOTS_PER_FRAME % len(PLOTS)
            self._plot(data, [(first + i) % len(PLOTS) for i in range(PLOTS_PER_FRAME)])
            if first == 0:
                recent = data[-min(len(data), 1000):]
                p, t = recent[:, CH["period"]], recent[:, CH["t"]]
                dt = float(t[1] - t[0]) if len(t) > 1 else 1e-3  # the trial's own period
                self.status["period_ms"] = float(np.median(p) * 1e3)
                self.status["jitter_us"] = float(np.std(p) * 1e6)
                self.status["late"] = int(np.count_nonzero(p > LATE_FACTOR * dt))
            last = data[-1]
            if self.runner.Omega_ref and self.runner.Omega_ref != self.ref_line.value():
                self.ref_line.setValue(self.runner.Omega_ref)
            if self.runner.state is State.RUNNING and self.bridge.busy:
                plan = self.runner.running_plan
                if plan is not None and plan.task == "sprint":
                    self.subject.show_cursors(last[CH["x_ref"]], last[CH["x_h"]])
                elif plan is not None:
                    self.subject.show_message("Swing at a comfortable rhythm")
        self._frame += 1
        if self._frame % 12 == 0:  # 5 Hz is as fast as anyone reads a status panel
            self._render_status()

    def _plot(self, data: np.ndarray, which: list[int]) -> None:
        """The plots ``which`` (indices into PLOTS): each pixel column's min and max of its
        samples, so a 1 ms spike stays on screen (a stride of every 16th sample could drop
        it), ~2 points a column to draw."""
        columns = max(50, int(self.plot_items[0].vb.width()))
        t, rows = peak_columns(data, columns, PLOT_RANGE_S)
        for i in which:
            key = PLOTS[i][0]
            for name in ("tau_s", "tau_cmd") if key == "tau" else (key,):
                self.curves[name].setData(t, rows[:, CH[name]])

    def _render_status(self) -> None:
        s, r = self.status, self.runner
        rate = 1e3 / s["period_ms"] if s.get("period_ms") else 0.0
        ic = "—" if r.I_c_calibrated is None else f"{r.I_c_calibrated:.3f}"
        oref = "—" if r.Omega_ref is None else f"{r.Omega_ref:.2f}"
        self.status_label.setText(
            f"<b>State:</b> {r.state.value}<br>{self._rig_line()}<b>Backend:</b> "
            f"{s.get('backend')} "
            f"({', '.join(x for x in (s.get('clock'), s.get('policy')) if x)})<br>"
            f"<b>Loop:</b> {rate:.0f} Hz, jitter "
            f"{s.get('jitter_us', 0):.0f} µs, late periods (last 1 s) {s.get('late', 0)}<br>"
            f"<b>Safety flags:</b> {s.get('flags', 0)}<br>{self._lsl_line()}"
            f"<b>Ω_ref:</b> {oref} rad/s &nbsp; "
            f"<b>I_c calibrated:</b> {ic} kg·m²<br><b>Progress:</b> {r.next_index}/"
            f"{len(r.s.plans)}{self._frames_line()}")

    def _lsl_line(self) -> str:
        """The rig file's Lab Streaming Layer (docs/lsl.md), when it has one."""
        lsl = self.runner.lsl
        return "" if lsl is None else f"<b>LSL:</b> {html.escape(lsl.summary(), quote=False)}<br>"

    def _rig_line(self) -> str:
        """Between trials: the rig as the worker's idle loop sees it (is it alive?)."""
        if self.bridge.busy:
            return ""
        idle = self.runner.idle_status
        if not idle:
            return "<b>Rig:</b> not started<br>"
        hb = idle.get("heartbeat_age_ms")
        return (f"<b>Rig (idle):</b> θ {idle['theta']:+.3f} rad, τ_s {idle['tau_s']:+.2f} N·m, "
                f"IMU {idle['acc']:+.1f} rad/s², {idle['gyro']:+.2f} rad/s; drive "
                f"{idle.get('drive', '?')}" + (f", heartbeat {hb:.0f} ms ago" if hb is not None
                                               else "") + f"; bus {idle.get('bus', '?')}<br>")

    def _frames_line(self) -> str:
        f = self.subject.frame_clock.intervals
        if len(f) < 2:
            return ""
        period = 1.0 / self.subject.refresh_hz()
        dropped = sum(1 for x in f if x > LATE_FACTOR * period)
        return (f"<br><b>Frames ({self.subject.timing_source}):</b> median "
                f"{np.median(f) * 1e3:.1f} ms, max {max(f) * 1e3:.0f} ms, dropped {dropped}")


def not_caught(res) -> bool:
    """A sprint trial that ran to its end without the cursors ever meeting (no t_c)."""
    return res.plan.task == "sprint" and res.outcome == Outcome.COMPLETE and res.t_c is None


def trial_summary(res, data: np.ndarray) -> str:
    """The schedule's one line for an ended trial: t_c, max Ω_h, the fault if any."""
    parts = []
    if res.t_c is not None:
        parts.append(f"t_c={res.t_c:.2f} s")
    elif not_caught(res):  # the trial does not measure agility: the operator must see it
        parts.append("target not caught")
    if len(data):
        parts.append(f"max Ω_h={np.max(data[:, CH['Omega_h']]):.2f}")
    if res.fault:
        parts.append(f"fault: {res.fault[:40]}")
    return ("  " + ", ".join(parts)) if parts else ""


def peak_columns(data: np.ndarray, columns: int, span_s: float) -> tuple[np.ndarray, np.ndarray]:
    """Decimate rows for a plot ``columns`` pixels wide spanning ``span_s``: per column, the
    rows holding each channel's min and max (pyqtgraph's "peak" mode, vectorised: 0.2 ms for
    12 000 rows, where pyqtgraph's own on the full data cost a 60 fps frame ~10 ms). Returns
    (t, rows) with 2 rows a column, in time order; short data comes back whole."""
    t = data[:, CH["t"]]
    dt = float(t[1] - t[0]) if len(t) > 1 else 1e-3
    per = max(1, int(span_s / dt / columns))  # samples per pixel column
    n = len(data) // per * per
    if per == 1 or n == 0:
        return t, data
    blocks = data[:n].reshape(-1, per, data.shape[1])
    lo, hi = blocks.min(axis=1), blocks.max(axis=1)
    out = np.empty((2 * len(blocks), data.shape[1]))
    out[0::2], out[1::2] = lo, hi
    times = blocks[:, 0, CH["t"]]
    tt = np.repeat(times, 2)
    if n < len(data):  # the newest samples that do not fill a column yet, as they are
        out, tt = np.vstack([out, data[n:]]), np.concatenate([tt, t[n:]])
    return tt, out
