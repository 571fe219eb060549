"""Studies across cores: `exotrial-run --subjects N --jobs J` and `exotrial-analyze --jobs J`
give the serial run's results, and Ctrl-C stops a study cleanly."""

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from exotrial.cli.analyze import main as analyze
from exotrial.cli.run import main as run
from exotrial.storage import read_session
from tests.conftest import DEMO_PROTOCOL


def _sessions(root: Path) -> dict[str, Path]:
    return {p.parent.parent.name: p.parent for p in root.rglob("session.json")}


@pytest.fixture(scope="module")
def studies(tmp_path_factory):
    out = {}
    for jobs in (2, 1):
        root = tmp_path_factory.mktemp(f"jobs{jobs}")
        assert run(["--subjects", "2", "--jobs", str(jobs), "--protocol", str(DEMO_PROTOCOL),
                    "--out", str(root)]) == 0
        out[jobs] = root
    return out


def test_a_parallel_study_is_the_serial_study(studies, capsys):
    par, ser = _sessions(studies[2]), _sessions(studies[1])
    assert sorted(par) == sorted(ser) == ["sim01", "sim02"]
    for subject in par:
        a, b = read_session(par[subject]), read_session(ser[subject])
        assert [st.file for st in a.trials] == [st.file for st in b.trials]
        for x, y in zip(a.trials, b.trials, strict=True):
            assert x.status == y.status == "complete"
            for name, v in x.trial.arrays.items():
                if name != "period":  # wall-clock periods are the one thing that differs
                    np.testing.assert_array_equal(v, y.trial.arrays[name])
        assert a.manifest["values"]["I_c_calibrated"]["value"] == \
            b.manifest["values"]["I_c_calibrated"]["value"]


def test_parallel_analysis_is_the_serial_analysis(studies, tmp_path):
    outs = []
    for jobs in (2, 1):
        out = tmp_path / f"a{jobs}"
        assert analyze([str(studies[1]), "--out", str(out), "--jobs", str(jobs)]) == 0
        outs.append(out)
    t2, t1 = (pd.read_csv(o / "trials.csv", keep_default_na=False) for o in outs)
    pd.testing.assert_frame_equal(t2, t1)
    s2, s1 = (json.loads((o / "summary.json").read_text()) for o in outs)
    assert s2["measures"] == s1["measures"] and s2["n_subjects"] == 2


def _group_alive(pgid: int) -> list[int]:
    alive = []
    for d in Path("/proc").iterdir():
        if d.name.isdigit():
            try:
                fields = (d / "stat").read_text().rsplit(")", 1)[1].split()
            except OSError:
                continue
            if int(fields[2]) == pgid and fields[0] != "Z":
                alive.append(int(d.name))
    return alive


def test_ctrl_c_stops_the_study_keeps_every_finished_trial_and_leaves_no_process(tmp_path):
    out = tmp_path / "study"
    proc = subprocess.Popen(
        [sys.executable, "-m", "exotrial.cli.run", "--subjects", "4", "--jobs", "2",
         "--protocol", str(DEMO_PROTOCOL), "--out", str(out)], stdout=subprocess.PIPE,
        stderr=subprocess.PIPE, text=True, start_new_session=True,
        # a terminal's Ctrl-C reaches it even when the tests run in the background (where
        # the shell started everything with SIGINT ignored, which a child inherits)
        preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    seen = ""
    deadline = time.monotonic() + 60
    while "2/7" not in seen and time.monotonic() < deadline:  # a few trials finished
        seen += proc.stdout.readline()
    os.killpg(proc.pid, signal.SIGINT)  # as a terminal's Ctrl-C: the whole process group
    stdout, stderr = proc.communicate(timeout=60)
    assert proc.returncode == 3, stderr
    assert "interrupted" in stdout + stderr and "Traceback" not in stderr
    assert "resumable" in stderr
    time.sleep(0.5)
    assert _group_alive(proc.pid) == []  # no worker process left behind
    folders = list(_sessions(out).values())
    assert 1 <= len(folders) <= 2  # the subjects not yet begun were never started
    for f in folders:
        s = read_session(f)
        assert s.trials and all(st.usable for st in s.trials)  # every recorded trial whole
        assert not s.partial_files
