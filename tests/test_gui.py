"""The GUI with pytest-qt, offscreen: controls per state, STOP, screenshots, --auto."""

import numpy as np
import pytest
from PySide6.QtCore import Qt

from exotrial.device.trial import CH
from exotrial.gui.bridge import RunnerBridge
from exotrial.gui.operator import OperatorWindow
from exotrial.gui.subject_view import SubjectView
from exotrial.session.runner import State
from exotrial.session.setup import new_session
from tests.conftest import DEMO_PROTOCOL, ROOT

SHORT = """\
name: gui
version: "1"
task: {trial_duration_s: 4, countdown_s: 0, rest_s: 0}
preferred_velocity: {duration_s: 2.5, discard_initial_s: 1}
blocks:
  - {kind: uncoupled, trials: 2, drop_first: false}
"""


def make(qtbot, tmp_path, protocol, clock, rig=ROOT / "rigs/sim.yaml"):
    runner = new_session(protocol, rig, "gui01", tmp_path, 2, "op", clock)
    runner.worker_config.max_period_s = 0.5  # not a deadline test: tolerate rare VM stalls
    runner.worker_config.max_late_per_1000 = 1000  # ... and a loaded 2-core VM's late periods
    bridge = RunnerBridge(runner)
    subject = SubjectView()
    win = OperatorWindow(bridge, subject)
    qtbot.addWidget(win)
    qtbot.addWidget(subject)
    win.show()
    subject.show()
    return runner, bridge, win, subject


@pytest.fixture
def fast(qtbot, tmp_path):
    runner, bridge, win, subject = make(qtbot, tmp_path, DEMO_PROTOCOL, "fast")
    yield runner, bridge, win, subject
    qtbot.waitUntil(lambda: not bridge.busy, timeout=30000)
    win.timer.stop()
    runner.close()


def test_controls_follow_the_state_table(fast, qtbot):
    runner, bridge, win, _ = fast
    assert win.buttons["start_next"].isEnabled()
    assert not win.buttons["resume"].isEnabled()
    assert "not allowed while READY" in win.buttons["resume"].toolTip()
    assert "no trial to repeat" in win.buttons["repeat"].toolTip()
    win.buttons["pause"].click()
    assert runner.state is State.PAUSED and win.buttons["resume"].isEnabled()
    assert not win.buttons["start_next"].isEnabled()
    win.buttons["resume"].click()
    win.buttons["start_next"].click()
    qtbot.waitUntil(lambda: len(runner.results) == 1 and not bridge.busy, timeout=30000)
    qtbot.waitUntil(lambda: "complete" in win.schedule.item(0).text())  # queued event shown
    win.update_controls()
    assert win.buttons["repeat"].isEnabled() and win.buttons["skip"].isEnabled()
    win.buttons["skip"].click()
    assert "skipped" in win.schedule.item(1).text()
    win.act("resume")  # refused: logged, not silently ignored
    assert win.log.item(0).text().startswith("refused:")


@pytest.mark.hazard("stop-not-honoured")
def test_stop_shortcut_from_anywhere_and_banner(fast, qtbot):
    runner, _, win, _ = fast
    win.note_edit.setFocus()
    qtbot.keyClick(win.note_edit, Qt.Key_Escape)
    assert runner.state is State.FAULT
    assert win.banner.isVisibleTo(win) and "operator stop" in win.banner.text()
    assert not win.buttons["start_next"].isEnabled() and win.buttons["reset"].isEnabled()
    win.buttons["reset"].click()
    assert runner.state is State.READY and not win.banner.isVisibleTo(win)


def test_notes_are_recorded(fast, qtbot):
    runner, _, win, _ = fast
    win.note_edit.setText("subject adjusted the strap")
    qtbot.keyClick(win.note_edit, Qt.Key_Return)
    (note,) = runner.s.store.manifest["notes"]
    assert note["text"] == "subject adjusted the strap" and note["trial"] == 0 and note["at"]
    assert win.log.item(0).text() == "note: subject adjusted the strap"  # the log's record
    logged = [e for e in __import__("exotrial.storage.sessionlog", fromlist=["read_log"])
              .read_log(runner.s.store.folder) if e["event"] == "note"]
    assert logged[0]["source"] == "operator window" and logged[0]["data"]["text"] == note["text"]
    res = runner.start_next()
    attrs = __import__("exotrial.storage", fromlist=["read_trial"]).read_trial(res.path).attrs
    assert attrs["operator_notes"] == "subject adjusted the strap"  # kept with its trial


def test_screenshots_mid_trial_show_the_cursors(qtbot, tmp_path):
    p = tmp_path / "short.yaml"
    p.write_text(SHORT)
    runner, bridge, win, subject = make(qtbot, tmp_path, p, "realtime")
    try:
        win.buttons["start_next"].click()  # PREFERRED
        qtbot.waitUntil(lambda: len(runner.results) == 1 and not bridge.busy, timeout=20000)
        assert runner.results[0].outcome == "complete", runner.results[0].fault
        # the button comes back once the window has seen the trial end (a queued event):
        # clicked before that, nothing starts and the old trial's samples are what is shown
        qtbot.waitUntil(lambda: win.buttons["start_next"].isEnabled(), timeout=5000)
        win.buttons["start_next"].click()  # UNCOUPLED sprint, real time
        qtbot.waitUntil(lambda: runner.running_plan is not None, timeout=5000)
        qtbot.waitUntil(lambda: len(bridge.samples) > 2000, timeout=20000)
        win.timer.stop()  # freeze the view: what is grabbed is what refresh() drew
        win.refresh()
        last = bridge.snapshot()[-1]
        assert subject.running, (subject.message, runner.state, bridge.busy, runner.running_plan,
                                 [(x.plan.label, x.outcome, x.fault) for x in runner.results])
        op, subj = win.grab().toImage(), subject.grab().toImage()
        op.save(str(tmp_path / "operator.png"))
        subj.save(str(tmp_path / "subject.png"))
        for img in (op, subj):
            px = np.array([img.pixelColor(x, y).value() for x in range(0, img.width(), 37)
                           for y in range(0, img.height(), 23)])
            assert px.std() > 10  # not blank
        x_ref, x_h = subject.cursor_px()
        assert abs(subject.x_ref - last[CH["x_ref"]]) < 0.2  # the session's cursors, now
        h = subject.height()
        assert subj.pixelColor(int(x_ref), int(h * 0.35)).name() == "#e8b04a"
        assert subj.pixelColor(int(x_h), int(h * 0.65)).name() == "#4ad2e8"
        qtbot.waitUntil(lambda: not bridge.busy, timeout=20000)
    finally:
        runner.close()


def _status_shown(win) -> str:
    """The status panel's text as the operator reads it (its HTML tags taken out)."""
    import re

    return re.sub(r"<[^>]+>", "", win.status_label.text())


def test_the_emg_rig_in_the_operator_window_records_emg_in_real_time(qtbot, tmp_path):
    """The GUI on the EMG rig: liblsl in the Qt process, the trial thread recording the
    amplifier. (Cyclic garbage collection in the trial thread freed Qt objects there and Qt
    crashed: gui/gui_gc.py runs it in the GUI thread.)"""
    from exotrial.storage import read_trial

    p = tmp_path / "short.yaml"
    p.write_text(SHORT)
    runner, bridge, win, subject = make(qtbot, tmp_path, p, "realtime", ROOT / "rigs/sim-emg.yaml")
    try:
        qtbot.waitUntil(lambda: win.buttons["start_next"].isEnabled(), timeout=30000)
        lsl_line = "LSL: outlets on; EMG 'exotrial-sim-emg': "
        assert lsl_line + "not found yet" in _status_shown(win)
        win.buttons["start_next"].click()
        qtbot.waitUntil(lambda: lsl_line + "recording (2 ch, 2000 Hz)"
                        in _status_shown(win), timeout=30000)
        qtbot.waitUntil(lambda: len(runner.results) == 1 and not bridge.busy, timeout=40000)
        r = runner.results[0]
        assert r.outcome == "complete", r.fault
        qtbot.waitUntil(lambda: lsl_line + "found (2 ch, 2000 Hz)" in _status_shown(win),
                        timeout=5000)
        tr = read_trial(r.path)
        emg = tr.streams["exotrial-sim-emg"]  # in real time, on the trial clock
        assert emg.t[0] <= 0.001 and emg.t[-1] >= tr.arrays["t"][-1] - 0.002
        assert not emg.stopped and len(emg.t) == pytest.approx(2 * len(tr.arrays["t"]), rel=0.01)
        assert abs(emg.attrs["clock_offset_s"]) < 1e-3  # known within 1 ms on one machine
        assert emg.attrs["clock_offset_uncertainty_s"] < 1e-3
    finally:
        win.timer.stop()
        runner.close()


def test_auto_runs_a_whole_session_and_exits_0(qtbot, tmp_path):
    from exotrial.gui.app import main

    code = main(["--auto", "--fast", "--out", str(tmp_path), "--screenshot",
                 str(tmp_path / "shots")])
    assert code == 0
    [folder] = list(tmp_path.glob("demo01/*"))
    assert len(list(folder.glob("trial-*.h5"))) == 7
    assert (tmp_path / "shots" / "operator.png").exists()


def test_setup_dialog_validates_on_pick(qtbot, write):
    from PySide6.QtWidgets import QDialogButtonBox

    from exotrial.gui.setup_dialog import SetupDialog

    d = SetupDialog(str(DEMO_PROTOCOL), str(ROOT / "rigs/sim.yaml"), "s01", "data")
    qtbot.addWidget(d)
    start = d.buttons.button(QDialogButtonBox.Ok)
    assert start.isEnabled() and "7 trials" in d.problems.text()
    bad = write('name: x\nversion: "1"\nblocks:\n  - kind: baseline\n    trails: 2\n')
    d.protocol.setText(str(bad))
    assert not start.isEnabled()
    assert f"{bad}:5:5: blocks[0].trails: unknown key `trails`" in d.problems.text()
    assert "did you mean `trials`?" in d.problems.text()
    d.protocol.setText(str(DEMO_PROTOCOL))
    d.subject.setText("")
    assert not start.isEnabled() and "subject id" in d.problems.text()
    d.subject.setText("../../evil")  # ids become folder names: refused inline
    assert not start.isEnabled()
    assert "subject id '../../evil' is not allowed" in d.problems.text()
    d.subject.setText("s01")
    assert start.isEnabled()


def test_auto_stops_after_three_faults_of_one_trial(qtbot, tmp_path):
    """--auto used to press Reset and Start next for ever on a trial that keeps faulting."""
    from exotrial.gui.app import parse
    from exotrial.gui.wiring import AppWiring

    ctl = AppWiring(parse(["--auto", "--fast", "--out", str(tmp_path)]))
    assert ctl.start()
    qtbot.addWidget(ctl.window)
    qtbot.addWidget(ctl.subject)
    ctl.runner.close()  # start() brought the rig up; the next trial starts a worker with:
    ctl.runner.worker_config.inject = {"sensor_fault": "full_scale", "sensor_at_s": 0.2}
    qtbot.waitUntil(lambda: ctl.finished, timeout=60000)
    assert ctl.exit_code == 3
    assert [x.plan.label for x in ctl.runner.results] == ["PREFERRED #1"] * 3


def test_a_rig_that_cannot_be_reached_is_one_line_and_leaves_no_session(tmp_path, capsys):
    """--auto with the CAN example rig on a machine without can0: one line naming the rig
    file, exit code 1, and no session folder."""
    from exotrial.gui.app import parse
    from exotrial.gui.wiring import AppWiring

    ctl = AppWiring(parse(["--auto", "--fast", "--rig", "can-example", "--out",
                               str(tmp_path)]))
    assert not ctl.start() and ctl.exit_code == 1
    line = capsys.readouterr().out.strip()
    assert line.startswith("exotrial-gui: rig ") and "can-example.yaml" in line
    assert "Traceback" not in line and "\n" not in line
    assert list(tmp_path.iterdir()) == []


def test_session_overview_after_trials_and_frame_timing_in_the_files(fast, qtbot, tmp_path):
    """Three trials in: the overview holds them (t_c of the sprints; the UNCOUPLED one
    point of its condition), the schedule has a one-line summary, each trial file
    has the window's frame timing, and a STOP leaves the subject display saying 'Stopped'."""
    from exotrial.storage import read_trial

    runner, bridge, win, subject = fast
    assert win.frame_stats() == {  # none drawn: every attribute all the same, frames 0
        "frames": 0, "frame_interval_median_s": pytest.approx(float("nan"), nan_ok=True),
        "frame_interval_p99_s": pytest.approx(float("nan"), nan_ok=True),
        "frame_interval_max_s": pytest.approx(float("nan"), nan_ok=True), "frames_dropped": 0,
        "refresh_hz": subject.refresh_hz(), "frame_timing": "timer"}
    # a simulated-time trial is over in a frame or two (the compiled loop): the frames the
    # display counts are stood in for, so that what reaches the file is known
    subject.frame_clock.intervals = [0.016, 0.017, 0.030]
    counted = win.frame_stats()
    assert counted["frames"] == 4 and counted["frames_dropped"] == 1
    assert counted["frame_interval_median_s"] == 0.017 and counted["frame_interval_max_s"] == 0.030
    runner.trial_extras[runner.trial_extras.index(win.frame_stats)] = lambda: dict(counted)
    for n in (1, 2, 3):
        qtbot.waitUntil(lambda: win.buttons["start_next"].isEnabled(), timeout=10000)
        win.buttons["start_next"].click()
        qtbot.waitUntil(lambda n=n: len(win.overview.points) == n, timeout=30000)
    points = win.overview.points
    assert [p["trial"] for p in points] == [1, 2, 3]
    assert [p["condition"] for p in points] == ["PREFERRED", "UNCOUPLED", "BASELINE"]
    assert points[1]["t_c"] is not None and not points[1]["dropped"]
    assert "Omega_ref:</b> " in win.overview.values.text() and "trial 1" in \
        win.overview.values.text()
    line = win.schedule.item(1).text()
    assert "t_c=" in line and "max Ω_h=" in line
    attrs = read_trial(runner.results[1].path).attrs
    assert {k: attrs[k] for k in counted} == counted  # the window's frame timing, in the file
    win.grab().save(str(tmp_path / "overview.png"))
    qtbot.waitUntil(lambda: win.buttons["start_next"].isEnabled(), timeout=10000)
    runner.stop()
    qtbot.waitUntil(lambda: subject.message == "Stopped", timeout=5000)


def test_idle_status_shows_the_rig_between_trials(fast, qtbot):
    runner, bridge, win, subject = fast
    runner.open_device()
    qtbot.waitUntil(lambda: bool(runner.idle_status), timeout=10000)
    win._render_status()
    text = win.status_label.text()
    assert "Rig (idle):</b> θ" in text and "drive disabled" in text and "bus simulated" in text


def test_setup_dialog_remembers_and_shows_whole_paths(qtbot, tmp_path):
    from exotrial.gui.setup_dialog import SetupDialog

    d = SetupDialog("demo", "sim", "s01", str(tmp_path / "d1"))
    qtbot.addWidget(d)
    full = str((ROOT / "exotrial/bundled/protocols/demo.yaml").resolve())
    assert d.protocol.toolTip() == full and d.shown["protocols"].toolTip() == full
    assert d.shown["protocols"].text().endswith("demo.yaml")  # elided in the middle
    d.rig.setText(str(ROOT / "rigs/can-sim.yaml"))
    d.buttons.accepted.emit()
    d.operator.setText("op9")
    d.buttons.accepted.emit()
    assert SetupDialog.remembered() == {"protocol": "demo", "rig": str(ROOT / "rigs/can-sim.yaml"),
                                        "out": str(tmp_path / "d1"), "operator": "op9"}


def test_the_operator_window_and_the_subject_screen_are_remembered(qtbot, tmp_path,
                                                                    monkeypatch):
    """The window's geometry is saved on quit and restored at the next launch, and the screen
    the subject display went to is the default next time (--fullscreen-screen overrides)."""
    from PySide6.QtWidgets import QApplication

    from exotrial.gui import wiring as mod
    from exotrial.gui.app import parse
    from exotrial.gui.setup_dialog import settings

    values = {"protocol": "demo", "rig": "sim", "subject": "g1", "out": str(tmp_path),
              "operator": "", "resume": None}
    monkeypatch.setattr(mod.SetupDialog, "exec", lambda self: mod.SetupDialog.Accepted)
    monkeypatch.setattr(mod.SetupDialog, "values", lambda self: values)  # Start pressed

    def launch(*extra):
        ctl = mod.AppWiring(parse(["--fast", "--out", str(tmp_path), *extra]))
        ctl.args.auto = False  # as with a display: the remembered choices apply
        assert ctl.start()
        qtbot.addWidget(ctl.window)
        qtbot.addWidget(ctl.subject)
        return ctl

    ctl = launch("--fullscreen-screen", "0")
    assert int(settings().value("subject_screen")) == 0
    w = ctl.window.minimumSizeHint().width()  # its minimum: wider than the offscreen 800
    ctl.window.setGeometry(5, 50, w, 520)
    ctl.remember_geometry()
    ctl.runner.close()
    QApplication.instance().aboutToQuit.disconnect(ctl.remember_geometry)
    again = launch()
    assert again.window.geometry().size().toTuple() == (w, 520)
    assert again.subject.isFullScreen()  # on the remembered screen 0
    again.runner.close()
    QApplication.instance().aboutToQuit.disconnect(again.remember_geometry)


def test_on_one_screen_the_subject_display_is_beside_the_operator_window(fast, qtbot):
    """A lab monitor and a laptop screen: side by side, neither over the other."""
    from PySide6.QtCore import QRect

    from exotrial.gui.wiring import place_side_by_side

    runner, bridge, win, subject = fast
    for w, h in ((1920, 1080), (1366, 768)):
        place_side_by_side(win, subject, QRect(0, 0, w, h))
        qtbot.wait(50)
        op, subj = win.geometry(), subject.geometry()
        assert not op.intersects(subj), (w, op, subj)
        assert subj.right() <= w and subj.width() >= w // 3 - 1


PLACE = """
import sys
from PySide6.QtWidgets import QApplication
from exotrial.gui.app import parse
from exotrial.gui.wiring import AppWiring
if __name__ == "__main__":  # the worker process is spawned: it imports this file
    app = QApplication([])
    ctl = AppWiring(parse(["--auto", "--fast", "--out", sys.argv[1]]))
    assert ctl.start()
    app.processEvents()
    s, w = ctl.subject, ctl.window
    print(s.screen().name(), s.isFullScreen(), w.geometry().intersects(s.geometry()), flush=True)
    ctl.finish(0)
    import os
    os._exit(0)  # skip the teardown of module-level Qt objects at exit (a test script only)
"""


@pytest.mark.parametrize("screens,expect", [
    ([("lab", 0, 1920, 1080), ("subject", 1920, 1280, 720)], "subject True"),
    ([("lab", 0, 1920, 1080)], "lab False False")])
def test_subject_display_full_screen_on_the_second_screen_else_beside(tmp_path, screens,
                                                                      expect):
    """Two screens: full screen on the second by default; one: beside, not over."""
    import json
    import subprocess
    import sys

    config = tmp_path / "screens.json"
    config.write_text(json.dumps({"screens": [
        {"name": n, "x": x, "y": 0, "width": w, "height": h, "logicalDpi": 96,
         "logicalBaseDpi": 96, "dpr": 1} for n, x, w, h in screens]}))
    env = {**__import__("os").environ, "QT_QPA_PLATFORM": f"offscreen:configfile={config}"}
    script = tmp_path / "place.py"
    script.write_text(PLACE)
    out = subprocess.run([sys.executable, str(script), str(tmp_path / "d")], env=env,
                         capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    [line] = [x for x in out.stdout.splitlines() if not x.startswith("exotrial-gui:")]
    assert line.startswith(expect), out.stdout


def test_a_one_sample_torque_spike_is_a_pixel_columns_extreme_on_screen(fast, qtbot):
    """12 s of flat torque with one 1 ms spike of 15 N·m: in the rendered frame, the torque
    plot has the sensor curve's colour at the spike's column, up to the spike's height (the
    old stride, every 16th sample, would have dropped this sample: 7777 % 16 != 0)."""
    from PySide6.QtCore import QPointF

    _, bridge, win, _ = fast
    win.timer.stop()
    rows = np.zeros((12000, bridge._buf.shape[1]))
    rows[:, CH["t"]] = np.arange(len(rows)) * 1e-3
    rows[7777, CH["tau_s"]] = 15.0
    bridge._on_rows(rows)
    win.resize(1280, 800)
    from exotrial.gui.operator import PLOTS, PLOTS_PER_FRAME

    for _ in range(-(-len(PLOTS) // PLOTS_PER_FRAME)):  # every plot (they take turns)
        win.refresh()
    qtbot.wait(50)
    img = win.plots.grab().toImage()
    vb = win.plot_items[-1].vb  # τ_s, τ_cmd

    def pixel(t: float, y: float) -> tuple[int, int]:
        p = win.plots.mapFromScene(vb.mapViewToScene(QPointF(t, y)))
        return round(p.x()), round(p.y())

    x0, y_top = pixel(7.777, 12.0)  # 80 % of the spike
    _, y_zero = pixel(7.777, 0.0)
    orange = [(x, y) for x in range(x0 - 2, x0 + 3) for y in range(y_top - 30, y_zero)
              if _near(img.pixelColor(x, y), (0xFF, 0x7F, 0x0E))]
    assert orange and min(y for _, y in orange) <= y_top, "the spike is not on screen"
    away, _ = pixel(3.0, 0.0)  # elsewhere the curve stays at 0
    assert not [y for y in range(y_top - 30, y_zero - 5)
                if _near(img.pixelColor(away, y), (0xFF, 0x7F, 0x0E))]


def _near(c, rgb, tol=60) -> bool:
    return all(abs(a - b) <= tol for a, b in zip((c.red(), c.green(), c.blue()), rgb,
                                                   strict=True))


def test_a_sprint_trial_without_t_c_says_target_not_caught(fast):
    """Issue 31, for a real session: a sprint trial that ran to its end without the cursors
    meeting does not measure agility, and the schedule line and the overview say so."""
    from exotrial.gui.operator import trial_summary
    from exotrial.session.runner import TrialResult

    runner, _, win, _ = fast
    plan = next(p for p in runner.s.plans if p.task == "sprint")
    res = TrialResult(plan, "complete", None, None)
    data = np.zeros((10, len(CH)))
    assert "target not caught" in trial_summary(res, data)
    assert "target not caught" not in trial_summary(TrialResult(plan, "complete", 3.2, None),
                                                    data)
    win.overview.trial_ended(res, data)
    assert f"target not caught:</b> trial {plan.seq + 1}" in win.overview.values.text()


def test_the_subject_display_fits_a_long_instruction_on_a_wide_screen(qtbot):
    """The longest instruction on a 16:9 display: whole, inside 90 % of the width (at an
    eighth of the height it ran off both edges, "Swing" read as "g")."""
    from exotrial.gui.subject_view import SubjectView

    view = SubjectView()
    qtbot.addWidget(view)
    view.resize(960, 540)
    view.show()
    view.show_message("Swing at a comfortable rhythm")
    qtbot.wait(20)
    img = view.grab().toImage()

    def lit(x: int) -> bool:  # any near-white pixel in the column
        return any(img.pixelColor(x, y).lightness() > 200 for y in range(0, 540, 2))

    assert any(lit(x) for x in range(430, 530))  # the text is there
    assert not any(lit(x) for x in (*range(0, 40), *range(920, 960)))  # and inside the margins


def test_the_first_run_announces_its_compile_with_progress(qtbot, tmp_path, monkeypatch,
                                                           capsys):
    """A machine that never compiled this exotrial: the cache folder empty, the worker's
    compile under way while the rig comes up (numba writing its index files one by one).
    exotrial-gui says so before the wait, says how far it is while it waits (the terminal;
    with a display, a progress dialog), and the operator window's log has the notice."""
    import time

    from exotrial.gui import wiring as mod
    from exotrial.gui.app import parse
    from exotrial.jit import cache

    empty = tmp_path / "cache"
    empty.mkdir()
    monkeypatch.setattr(cache, "cache_dir", lambda: empty)  # cleared
    monkeypatch.setattr(mod, "PROGRESS_EVERY_S", 0.1)
    real_bring_up, shown = mod.bring_up, []

    def compiling_bring_up(runner, new):
        for i in range(3):  # the compile, three functions in 0.6 s
            (empty / f"k.f{i}-1.py311.nbi").write_bytes(b"")
            time.sleep(0.2)
        cache.mark_compiled()
        real_bring_up(runner, new=new)

    monkeypatch.setattr(mod, "bring_up", compiling_bring_up)
    real_dialog = mod.compile_dialog
    monkeypatch.setattr(mod, "compile_dialog",
                        lambda notice: shown.append(real_dialog(notice)) or shown[-1])
    ctl = mod.AppWiring(parse(["--fast", "--out", str(tmp_path / "d")]))
    ctl.args.auto = False  # as with a display
    monkeypatch.setattr(mod.SetupDialog, "exec", lambda self: mod.SetupDialog.Accepted)
    monkeypatch.setattr(mod.SetupDialog, "values", lambda self: {
        "protocol": "demo", "rig": "sim", "subject": "fr1", "out": str(tmp_path / "d"),
        "operator": "", "resume": None})
    assert ctl.start()
    qtbot.addWidget(ctl.window)
    qtbot.addWidget(ctl.subject)
    out = capsys.readouterr().out
    first, *rest = [line for line in out.splitlines() if "compil" in line]
    assert first.startswith("exotrial-gui: first run of this exotrial on this machine: "
                            "compiling the 1 kHz loop") and str(empty) in first
    assert rest and all("functions so far" in line for line in rest)
    assert shown and "functions so far" in shown[0].labelText()
    assert not shown[0].isVisible()  # closed once the rig was up
    log = [ctl.window.log.item(i).text() for i in range(ctl.window.log.count())]
    assert any(line.startswith("first run of this exotrial") for line in log)
    ctl.runner.close()
    from PySide6.QtWidgets import QApplication
    QApplication.instance().aboutToQuit.disconnect(ctl.remember_geometry)


@pytest.mark.slow
def test_exotrial_gui_on_a_cleared_cache_announces_the_compile(tmp_path):
    """The real thing (about a minute): the kernel cache cleared, `exotrial-gui` (offscreen,
    no display: --auto in simulated time) says it compiles, says how far it is, and runs
    the demo session to its end."""
    import os
    import subprocess
    import sys

    env = {**os.environ, "EXOTRIAL_CACHE_DIR": str(tmp_path / "cache"),
           "QT_QPA_PLATFORM": "offscreen"}
    env.pop("NUMBA_CACHE_DIR", None)
    done = subprocess.run([sys.executable, "-m", "exotrial.cli.gui", "--auto", "--fast",
                           "--out", str(tmp_path / "d")], env=env, capture_output=True,
                          text=True, timeout=600, cwd=tmp_path)
    assert done.returncode == 0, done.stderr[-2000:]
    lines = done.stdout.splitlines()
    assert any("first run of this exotrial on this machine: compiling the 1 kHz loop" in x
               for x in lines)
    assert any("functions so far" in x for x in lines)
    assert (tmp_path / "cache").is_dir()


def test_a_trials_frames_never_count_the_wait_since_the_last_trial():
    """With swap timing nothing is drawn between trials: the next trial's first interval had
    been the whole wait (17 s in a demo session, its longest 'frame', a dropped one)."""
    import time

    from exotrial.gui.subject_view import FrameClock

    clock = FrameClock()
    clock.recording = True
    for _ in range(3):
        clock.tick()
        time.sleep(0.01)
    assert clock.stats(60.0, "swap")["frames"] == 3
    clock.tick()  # the trial's last frames, after its stats were taken
    clock.recording = False  # between trials: no frame at all
    time.sleep(0.2)
    clock.recording = True
    for _ in range(3):
        clock.tick()
        time.sleep(0.01)
    stats = clock.stats(60.0, "swap")
    assert stats["frames"] == 3 and stats["frame_interval_max_s"] < 0.15, stats
