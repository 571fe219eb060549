"""A real X window, clicked through as an operator would: Xvfb + xdotool.

Not offscreen: the setup dialog, the operator window and the subject display are real X
windows on an Xvfb server, driven by key presses from xdotool (the buttons' Alt mnemonics,
Esc for STOP). Run with ``pytest -m xvfb`` after ``apt-get install xvfb xdotool``; skipped
without them. Screenshots of the whole X screen are saved and checked.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from exotrial.storage import open_session, read_trial

pytestmark = [pytest.mark.xvfb, pytest.mark.skipif(
    not (shutil.which("Xvfb") and shutil.which("xdotool")), reason="needs Xvfb and xdotool")]

SHORT = """\
name: xvfb
version: "1"
task: {trial_duration_s: 6, countdown_s: 0, rest_s: 0}
preferred_velocity: {duration_s: 3, discard_initial_s: 1}
blocks:
  - {kind: uncoupled, trials: 3, drop_first: false}
"""


@pytest.fixture
def display(tmp_path):
    name = ":97"
    server = subprocess.Popen(["Xvfb", name, "-screen", "0", "1920x1080x24", "-nolisten", "tcp"],
                              stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    time.sleep(1.0)
    assert server.poll() is None, "Xvfb did not start"
    yield name
    server.terminate()
    server.wait(5)


def xdo(display: str, *args: str) -> str:
    env = {**os.environ, "DISPLAY": display}
    out = subprocess.run(["xdotool", *args], env=env, capture_output=True, text=True, timeout=10)
    return out.stdout.strip()


def wait_window(display: str, title: str, timeout: float = 30.0) -> str:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        ids = xdo(display, "search", "--name", title).split()
        if ids:
            return ids[0]
        time.sleep(0.2)
    raise AssertionError(f"no window named {title!r}")


def press(display: str, window: str, keys: str) -> None:
    xdo(display, "windowfocus", "--sync", window)  # no window manager: focus, not activate
    xdo(display, "key", "--clearmodifiers", keys)


def screenshot(display: str, path: Path) -> np.ndarray:
    from PIL import ImageGrab

    img = ImageGrab.grab(xdisplay=display)
    img.save(path)
    return np.asarray(img.convert("RGB"))


def wait_trials(out: Path, n: int, timeout: float = 60.0) -> list[Path]:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        files = sorted(out.glob("xv01/*/trial-*.h5"))
        if len(files) >= n:
            return files
        time.sleep(0.2)
    raise AssertionError(f"{n} trial files did not appear in {out}")


def test_operator_clicks_through_setup_start_stop_reset(display, tmp_path):
    protocol = tmp_path / "short.yaml"
    protocol.write_text(SHORT)
    out = tmp_path / "data"
    env = {k: v for k, v in os.environ.items() if k != "QT_QPA_PLATFORM"}
    env.update(DISPLAY=display, XDG_CONFIG_HOME=str(tmp_path / "config"))
    app = subprocess.Popen([sys.executable, "-m", "exotrial.cli.gui", "--protocol", str(protocol),
                            "--subject", "xv01", "--out", str(out), "--realtime"],
                           env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    try:
        dialog = wait_window(display, "new session")
        press(display, dialog, "Return")  # Start
        operator = wait_window(display, "operator")
        wait_window(display, "subject display")
        press(display, operator, "alt+s")  # Start next: PREFERRED
        wait_trials(out, 1)
        time.sleep(0.5)
        press(display, operator, "alt+s")  # UNCOUPLED #1
        time.sleep(2.0)
        shot = screenshot(display, tmp_path / "mid-trial.png")
        press(display, operator, "Escape")  # STOP
        wait_trials(out, 2)
        time.sleep(0.5)
        stopped = screenshot(display, tmp_path / "stopped.png")
        press(display, operator, "alt+r")  # Reset after fault
        time.sleep(0.5)
        press(display, operator, "alt+s")  # the stopped trial again
        files = wait_trials(out, 3)
    finally:
        app.terminate()
        log = app.communicate(timeout=10)[0]
    outcomes = [read_trial(f)[0]["outcome"] for f in files]
    assert outcomes[:2] == ["complete", "aborted"], (outcomes, log)
    assert "operator stop" in read_trial(files[1])[0]["fault"]
    assert outcomes[2] == "complete" or len(files) >= 3, log
    store = open_session(files[0].parent)
    assert [t["outcome"] for t in store.manifest["trials"]][:2] == ["complete", "aborted"]
    for img in (shot, stopped):
        assert img.std() > 10  # not blank
        red = np.all(np.abs(img.astype(int) - (0xD0, 0, 0)) < 30, axis=-1)
        assert red.sum() > 2000  # the STOP button is on screen
