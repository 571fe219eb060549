"""Wires setup -> runner -> bridge -> windows, and the auto-driver that presses the buttons."""

from __future__ import annotations

import json
import threading
import time
from pathlib import Path

from PySide6.QtCore import QCoreApplication, QTimer
from PySide6.QtGui import QGuiApplication
from PySide6.QtWidgets import QApplication, QDialog, QMessageBox, QProgressDialog

from ..device.unreachable import RigUnreachable
from ..jit.cache import compile_progress, first_run_notice
from ..protocol import ProtocolError
from ..protocol.bundled import bundled_dir
from ..session.events import RunnerEvent
from ..session.runner import MAX_TRIES, State
from ..session.setup import RigChanged, bring_up, new_session, resume_session
from ..storage import StorageError
from ..storage.ids import InvalidId
from .bridge import RunnerBridge
from .operator import OperatorWindow
from .setup_dialog import SetupDialog, settings
from .subject_view import subject_view

PROGRESS_EVERY_S = 5.0  # the first run's compile: a progress line in the terminal this often
DEFAULTS = {"protocol": str(bundled_dir("protocols") / "demo.yaml"),
            "rig": str(bundled_dir("rigs") / "sim.yaml"), "out": "data"}


def place_side_by_side(operator, subject, area) -> None:
    """The operator window on the left of ``area``, the subject display on its right, sized
    so that neither covers the other (the subject display gets at least a third)."""
    gap = 8  # room for a window manager's frame
    subject_w = max(area.width() // 3, min(640, area.width() - 900))
    operator_w = area.width() - subject_w - gap
    operator.setGeometry(area.x(), area.y(), operator_w, area.height())
    subject.setGeometry(area.x() + operator_w + gap, area.y(), subject_w,
                        min(area.height(), subject_w * 9 // 16 + 1))


class AppWiring:
    """The application's wiring (not a control law): the setup dialog, the session runner,
    the Qt bridge and the two windows, made and connected for one run of ``exotrial-gui``."""

    def __init__(self, args):
        self.args = args
        self.finished = False
        self.exit_code = 0
        self.shots_taken = False
        self.looping = False  # app.exec() is running (main sets it)
        self.first_run = ""  # the kernels' first compile, announced before the wait

    def start(self) -> bool:
        a = self.args
        # explicit arguments first; then (in the dialog) what the operator chose last time;
        # then the bundled demo on the simulated rig. --auto never uses the remembered ones.
        remembered = {} if a.auto else SetupDialog.remembered()
        values = {"subject": a.subject, "resume": a.resume,
                  "operator": a.operator or remembered.get("operator", "")}
        for key, default in DEFAULTS.items():
            values[key] = getattr(a, key) or remembered.get(key) or default
        while True:  # the setup dialog until a session opens with its rig up
            if not a.auto:
                dlg = SetupDialog(values["protocol"], values["rig"], values["subject"],
                                  values["out"], values["operator"])
                if dlg.exec() != QDialog.DialogCode.Accepted:
                    return False
                values = dlg.values()
            problem = self._open(values)
            if problem is None:
                break
            print(f"exotrial-gui: {problem}")
            if a.auto:
                self.exit_code = 1  # invalid input, as exotrial-run says it
                return False
            QMessageBox.critical(None, "exotrial", problem)
        self.bridge = RunnerBridge(self.runner)
        self.subject = subject_view()
        self.window = OperatorWindow(self.bridge, self.subject)
        geometry = None if a.auto else settings().value("operator_geometry")
        if geometry is not None:  # where the operator left it last time
            self.window.restoreGeometry(geometry)
        self.window.show()
        if not a.auto:  # where the operator leaves it, for the next launch
            _app().aboutToQuit.connect(self.remember_geometry)
        screen = a.fullscreen_screen
        if screen is None and not a.auto and settings().value("subject_screen") is not None:
            screen = int(settings().value("subject_screen"))  # --fullscreen-screen overrides
        self._place_subject(screen)
        self.bridge.happened.connect(self.on_event)
        print(f"exotrial-gui: session {self.runner.s.store.folder}", flush=True)
        if self.first_run and self.first_run not in self.runner.notices:
            self.window.log_line(self.first_run)  # the compile is over: said, now logged
        for notice in self.runner.notices:
            if notice != self.first_run:  # said already, before the wait
                print(f"exotrial-gui: {notice}", flush=True)
            self.window.log_line(notice)
        if a.auto:
            self.auto = QTimer()
            self.auto.timeout.connect(self.drive)
            self.auto.start(50)
        return True

    def _open(self, values: dict) -> str | None:
        """Open the session and bring its rig up; the one-line problem, or None."""
        a = self.args
        clock = "fast" if a.fast else "realtime"
        try:
            self.runner = (resume_session(values["resume"], clock) if values["resume"] else
                           new_session(values["protocol"], values["rig"], values["subject"],
                                       values["out"], a.seed, values["operator"], clock))
        except (ProtocolError, StorageError, InvalidId, RigChanged) as e:
            return str(e)
        if a.fast and a.pace > 0:  # simulated time an operator can follow (and STOP)
            self.runner.worker_config.pace = a.pace
        self.first_run = first_run_notice()
        try:
            if self.first_run:  # the window is not up yet: the terminal hears it now, the log
                print(f"exotrial-gui: {self.first_run}", flush=True)  # later
                self._bring_up_compiling(new=not values["resume"])
            else:
                bring_up(self.runner, new=not values["resume"])
        except RigUnreachable as e:
            self.runner.close()
            return str(e)
        return None

    def _bring_up_compiling(self, new: bool) -> None:
        """The first run on a machine: the rig brought up (its worker compiling the 1 kHz loop,
        about a minute) in a thread, while this thread says how far the compile is, in the
        terminal every 5 s and, with a display, in a progress dialog."""
        done, failed = threading.Event(), []

        def work() -> None:
            try:
                bring_up(self.runner, new=new)
            except BaseException as e:  # noqa: BLE001 - raised again in this thread
                failed.append(e)
            finally:
                done.set()

        started, said = time.monotonic(), time.monotonic()
        dialog = None if self.args.auto else compile_dialog(self.first_run)
        threading.Thread(target=work, name="bring-up", daemon=True).start()
        while not done.wait(0.05):
            line, percent = compile_progress(started)
            if time.monotonic() - said >= PROGRESS_EVERY_S:
                said = time.monotonic()
                print(f"exotrial-gui: {line}", flush=True)
            if dialog is not None:
                dialog.setLabelText(f"{self.first_run}\n\n{line}")
                dialog.setValue(percent)
            QApplication.processEvents()
        if dialog is not None:
            dialog.close()
        if failed:
            raise failed[0]

    def _place_subject(self, screen_no: int | None) -> None:
        """Full screen on the chosen screen (default: the second, if there is one); on one
        screen, a window beside the operator window, never over its controls."""
        screens = QGuiApplication.screens()
        if screen_no is None and len(screens) > 1:
            screen_no = 1
        if screen_no is not None and 0 <= screen_no < len(screens):
            settings().setValue("subject_screen", screen_no)
            self.subject.setScreen(screens[screen_no])
            self.subject.move(screens[screen_no].geometry().topLeft())
            self.subject.showFullScreen()
            return
        place_side_by_side(self.window, self.subject, screens[0].availableGeometry())
        self.subject.show()

    def drive(self) -> None:
        """--auto: press what an operator would press, through the same buttons."""
        r, w = self.runner, self.window
        if r.state is State.DONE and not self.bridge.busy:
            if self.args.screenshot and not self.shots_taken:  # every trial was over between
                self.screenshots(Path(self.args.screenshot))  # two looks: the last one's plots
            self.finish(0)
        elif r.state is State.FAULT and not self.bridge.busy:
            last = r.results[-1] if r.results else None
            tries = 0
            for res in reversed(r.results):  # consecutive faults of the same trial
                if last is None or res.plan.seq != last.plan.seq or not res.fault:
                    break
                tries += 1
            # as headless: stop, the session stays resumable
            if last is not None and tries >= MAX_TRIES:
                print(f"exotrial-gui: {last.plan.label} ended in a fault {tries} times in a "
                      f"row (last: {last.fault}); resume with --resume "
                      f"{r.s.store.folder}", flush=True)
                self.finish(3)
                return
            w.buttons["reset"].click()
        elif r.state is State.READY and not self.bridge.busy:
            w.buttons["start_next"].click()
        # mid-session: a sprint trial running with three trials in the overview (or the
        # last trials, in a shorter session)
        enough = len(r.results) >= min(3, len(r.s.plans) - 1)
        if (self.args.screenshot and not self.shots_taken and r.state is State.RUNNING
                and r.running_plan is not None and r.running_plan.task == "sprint" and enough
                and len(self.bridge.samples) > 2500):
            self.screenshots(Path(self.args.screenshot))

    def screenshots(self, folder: Path) -> None:
        folder.mkdir(parents=True, exist_ok=True)
        self.window.refresh()
        self.window._render_status()
        self.window.grab().save(str(folder / "operator.png"))  # at the size it has
        self.subject.grab().save(str(folder / "subject.png"))
        (folder / "operator-panels.json").write_text(json.dumps(self.window.panel_geometry(),
                                                                indent=1))
        self.shots_taken = True
        print(f"exotrial-gui: screenshots in {folder}", flush=True)

    def on_event(self, what: str, info: dict) -> None:
        if what == RunnerEvent.ERROR and self.args.auto:
            print(f"exotrial-gui: {info['reason']}", flush=True)
            self.finish(1)

    def remember_geometry(self) -> None:
        settings().setValue("operator_geometry", self.window.saveGeometry())

    def finish(self, code: int) -> None:
        if self.finished:
            return
        self.finished, self.exit_code = True, code
        self.auto.stop()
        self.window.timer.stop()
        self.runner.close()
        n = len(self.runner.results)
        print(f"exotrial-gui: {n} trials recorded in {self.runner.s.store.folder}", flush=True)
        if self.looping:  # only an event loop of ours is ended: an exit() with none running
            _app().exit(code)  # (a test's) stops queued signals arriving


def compile_dialog(notice: str) -> QProgressDialog:
    """The first run's compile, shown before the operator window opens (it cannot be
    cancelled: the worker needs its loop)."""
    dialog = QProgressDialog(notice, "", 0, 100)
    dialog.setWindowTitle("exotrial: first run on this machine")
    dialog.setCancelButton(None)  # Qt's way to have none
    dialog.setMinimumDuration(0)
    dialog.setMinimumWidth(560)
    dialog.show()
    return dialog


def _app() -> QCoreApplication:
    """The running application (the GUI always makes one before any of this runs)."""
    app = QApplication.instance()
    assert app is not None, "no QApplication"
    return app
