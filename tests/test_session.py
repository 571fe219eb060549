"""Session runner + storage end to end on the simulated rig, actions, resume, crash safety."""

import contextlib
import json
import os
import shutil
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

from exotrial.protocol import Condition
from exotrial.session.runner import ActionRefused, State
from exotrial.session.setup import new_session, resume_session
from exotrial.storage import StorageError, open_session, read_session, read_trial
from tests.conftest import DEMO_PROTOCOL, ROOT

RIG = ROOT / "rigs" / "sim.yaml"


@pytest.fixture
def runner(tmp_path):
    r = new_session(DEMO_PROTOCOL, RIG, "s1", tmp_path, seed=3)
    yield r
    r.close()


def test_demo_session_end_to_end(runner):
    events = []
    runner.listeners.append(lambda what, info: events.append(what))
    results = runner.run_all()
    assert runner.state is State.DONE
    assert [r.outcome for r in results] == ["complete"] * len(results)
    m = open_session(runner.s.store.folder).manifest
    assert m["values"]["Omega_ref"]["value"] == pytest.approx(
        1.2 * m["values"]["Omega_pref"]["value"])
    ic = m["values"]["I_c_calibrated"]
    assert -0.2 < ic["value"] < 0 and ic["set_by"] == "simulated subject reported difficulty"
    assert m["protocol_sha256"] and "blocks" in m["protocol_text"]
    for t in m["trials"]:
        rec = read_trial(runner.s.store.folder / t["file"])
        attrs, ch = rec.attrs, rec.arrays
        assert attrs["outcome"] == "complete" and len(ch["t"]) > 1000
        assert set(ch) >= {"theta", "Omega_h", "e_x", "tau_cmd", "I_c", "tau_s"}
    catch = [r for r in results if r.plan.catch]
    assert {r.plan.catch.value for r in catch} == {"ic_off_window", "ic_off"}
    window = next(r for r in catch if r.plan.catch.value == "ic_off_window")
    ch = read_trial(window.path).arrays
    t, I_c = ch["t"], ch["I_c"]
    assert np.all(I_c[(t > 5.01) & (t < 7.99)] == 0) and np.all(I_c[t < 4.99] == ic["value"])
    assert "trial_ended" in events and "calibrated" in events


def test_sensor_zero_taken_before_the_first_coupled_trial_recorded_and_applied(tmp_path):
    rig = tmp_path / "rig.yaml"  # a torque sensor 0.3 N m off zero, an IMU 0.4 rad/s² off
    rig.write_text(RIG.read_text() + "\nsim:\n  truth: {imu_acc_bias: 0.4}\n")
    r = new_session(DEMO_PROTOCOL, rig, "z1", tmp_path / "d", seed=3)
    events = []
    r.listeners.append(lambda what, info: events.append((what, info)))
    r.run_all()
    v = r.s.store.manifest["values"]
    first_coupled = next(p.seq for p in r.s.plans if p.coupled)
    assert v["tau_offset"]["before_trial"] == first_coupled == v["imu_bias"]["before_trial"]
    assert v["imu_bias"]["value"] == pytest.approx(0.4, abs=3 * v["imu_bias"]["standard_error"])
    assert abs(v["tau_offset"]["value"]) < 0.01 and "at rest" in v["tau_offset"]["how"]
    assert [w for w, _ in events].count("tared") == 1
    for res in r.results:
        a = read_trial(res.path).attrs
        applied = a["imu_bias_applied"]
        assert applied == (v["imu_bias"]["value"] if res.plan.seq >= first_coupled else 0.0)
    again = resume_session(r.s.store.folder)  # a resumed session keeps its zero
    assert again.sensor_zero == (v["tau_offset"]["value"], v["imu_bias"]["value"])
    again.close()


def test_a_sensor_zero_that_faults_refuses_the_trial_and_records_no_zero(tmp_path):
    r = new_session(DEMO_PROTOCOL, RIG, "z2", tmp_path, seed=3)
    # the torque sensor stops 0.5 s into every trial: the uncoupled trials do not need it, the
    # tare before the first coupled trial does
    r.worker_config.inject = {"sensor_drop": "torque", "sensor_drop_at_s": 0.5}
    try:
        assert [r.start_next().outcome for _ in range(2)] == ["complete", "complete"]
        res = r.start_next()
        assert res.outcome == "refused" and res.plan.coupled
        assert "sensor zero before" in res.fault and "stale" in res.fault
        assert r.state is State.FAULT and r.sensor_zero is None
        assert "tau_offset" not in r.s.store.manifest["values"]
        assert len(r.s.store.manifest["trials"]) == 2  # nothing recorded for the refused trial
    finally:
        r.close()


@pytest.mark.parametrize("applied", [0.0, 0.4])
def test_the_loop_subtracts_the_sensor_zero(applied):
    from exotrial.control.controller import Controller
    from exotrial.control.params import ControllerParams, DriveModel
    from exotrial.device.safety import Safety, SafetyLimits
    from exotrial.device.trial import CH, TrialLoop, TrialSpec
    from exotrial.sim.rig import SimRig
    from exotrial.sim.truth import PlantTruth

    truth = PlantTruth.from_model(DriveModel(), imu_acc_bias=0.4, imu_acc_noise=0.2)
    rig = SimRig(truth, None, 1e-3, 5)
    spec = TrialSpec(2.0, True, False, ((0.0, 0.0),), 0.0, 1.0, excitation=(0.0,) * 2000,
                     imu_bias=applied, tau_offset=0.25, rest=True)
    loop = TrialLoop(spec, rig, Controller(DriveModel(), ControllerParams()),
                     Safety(SafetyLimits(), 1e-3), 1e-3)
    data = loop.run_fast()
    assert np.mean(data[:, CH["acc"]]) == pytest.approx(0.4 - applied, abs=0.05)
    assert np.mean(data[:, CH["tau_s"]]) == pytest.approx(-0.25, abs=0.01)


def test_actions_refused_with_reasons(runner):
    with pytest.raises(ActionRefused, match="not allowed while READY"):
        runner.resume()
    with pytest.raises(ActionRefused, match="no trial to repeat"):
        runner.repeat()
    with pytest.raises(ActionRefused, match="not allowed while READY"):
        runner.mark_difficulty()
    runner.pause()
    assert runner.state is State.PAUSED
    with pytest.raises(ActionRefused):
        runner.start_next()
    runner.resume()
    runner.start_next()
    runner.repeat()
    assert runner.next_index == 0
    runner.stop()
    assert runner.state is State.FAULT
    with pytest.raises(ActionRefused):
        runner.start_next()
    runner.reset()
    runner.skip()
    assert runner.next_index == 1


def test_resume_continues_with_values(runner):
    for _ in range(4):  # PREFERRED, UNCOUPLED, BASELINE, CALIBRATION
        runner.start_next()
    folder = runner.s.store.folder
    again = resume_session(folder)
    assert again.Omega_ref == runner.Omega_ref
    assert again.I_c_calibrated == runner.I_c_calibrated
    assert again.s.plans[again.next_index].condition is Condition.ASSIST
    again.run_all()
    assert len(open_session(folder).manifest["trials"]) == len(runner.s.plans)


@pytest.mark.hazard("data-loss")
def test_never_overwrites(runner):
    runner.start_next()
    store = runner.s.store
    plan = runner.results[0].plan
    from exotrial.session.provenance import plan_attrs

    (store.folder / "trial-0000-PREFERRED-1-a2.h5").write_bytes(b"someone else's")
    with pytest.raises(StorageError, match="never overwrites"):  # the next attempt's name
        store.write_trial(plan_attrs(plan), (("t", "s"),), np.zeros((3, 1)), {}, [])
    assert (store.folder / "trial-0000-PREFERRED-1-a2.h5").read_bytes() == b"someone else's"


def test_bad_files_get_clear_errors(tmp_path):
    with pytest.raises(StorageError, match="not a session folder"):
        open_session(tmp_path)
    (tmp_path / "session.json").write_text("{not json")
    with pytest.raises(StorageError, match="corrupt manifest"):
        open_session(tmp_path)
    bad = tmp_path / "x.h5"
    bad.write_bytes(b"\x89HDF\r\n garbage")
    with pytest.raises(StorageError, match="cannot be read as HDF5"):
        read_trial(bad)


def test_disk_full_refused(runner, monkeypatch):
    import shutil

    from exotrial.storage import store as store_mod

    monkeypatch.setattr(store_mod.shutil, "disk_usage",
                        lambda p: shutil._ntuple_diskusage(10, 10, 1024))
    with pytest.raises(StorageError, match="MB free"):
        runner.start_next()


@pytest.mark.parametrize("delay", [0.1, 0.35])  # the slow crash loop tries 20 delays
@pytest.mark.hazard("data-loss")
def test_sigkill_mid_session_leaves_completed_trials_readable(tmp_path, delay):
    proc = subprocess.Popen([sys.executable, "-m", "exotrial.cli.run", "--protocol",
                             str(DEMO_PROTOCOL), "--rig", str(RIG), "--out", str(tmp_path)],
                            cwd=ROOT, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    deadline = time.monotonic() + 30
    while not list(tmp_path.glob("*/*/session.json")) and time.monotonic() < deadline:
        time.sleep(0.01)
    time.sleep(delay)  # then kill at some moment inside the trials
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait()
    folder = next(tmp_path.glob("*/*"))
    open_session(folder)  # lists a trial whose manifest update the kill interrupted
    m = json.loads((folder / "session.json").read_text())
    for t in m["trials"]:
        rec = read_trial(folder / t["file"])
        attrs, ch = rec.attrs, rec.arrays
        assert attrs["outcome"] == "complete" and len(ch["t"]) > 0
    assert not [p for p in folder.iterdir() if p.suffix == ".h5" and p.name not in
                {t["file"] for t in m["trials"]}]  # no listed-less finished files
    # every line whole; at delay 0 the kill may land after the manifest and before the log's
    # first line (seen on a loaded machine), so an empty log is a whole one too
    lines = (folder / "session.log.jsonl").read_text().splitlines()
    assert all(json.loads(line) for line in lines)
    again = resume_session(folder)
    again.run_all()
    assert len(open_session(folder).manifest["trials"]) == len(again.s.plans)
    log = read_session(folder).log  # one log: the killed run's lines, then the resume's
    assert list(log.event[log.event == "session"].index) and "resumed" in set(
        d.get("opened") for d in log.data[log.event == "session"])


def test_a_trial_that_cannot_be_written_is_kept_and_written_at_reset(runner, monkeypatch):
    """ENOSPC (or EIO) while the trial's file is written: the trial is kept (memory and a
    spill file elsewhere), the session stops in FAULT, earlier trials are intact, and Reset
    once the disk takes writes again writes it, with its original timestamps, before anything
    else runs."""
    from exotrial.storage import spill
    from exotrial.storage.store import SessionStore

    runner.start_next()
    first = runner.results[0].path
    write_h5 = SessionStore._write_h5

    def full(*a, **k):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(SessionStore, "_write_h5", staticmethod(full))
    res = runner.start_next()
    assert res.outcome == "kept" and "No space left" in res.fault and runner.state is State.FAULT
    assert "Free space on that disk, then Reset" in res.fault
    assert read_trial(first).attrs["outcome"] == "complete"
    assert not list(runner.s.store.folder.glob("*.tmp"))
    (kept,) = spill.waiting(runner.s.store.folder)
    assert res.path == kept and str(kept) in res.fault
    runner.reset()  # the disk still full: the fault stays, the trial still kept
    assert runner.state is State.FAULT and spill.waiting(runner.s.store.folder) == [kept]
    started_at = spill.load(kept)[3]["started_at"]
    monkeypatch.setattr(SessionStore, "_write_h5", staticmethod(write_h5))
    runner.reset()
    assert runner.state is State.READY and not spill.waiting(runner.s.store.folder)
    m = runner.s.store.manifest
    assert [t["seq"] for t in m["trials"]] == [0, 1]
    rec = read_trial(runner.s.store.folder / m["trials"][1]["file"])
    assert rec.attrs["outcome"] == "complete" and len(rec.arrays["t"]) > 1000
    assert rec.attrs["started_at"] == started_at  # when it ran, not when it was written
    assert runner.next_index == 2
    runner.start_next()
    assert runner.results[-1].outcome == "complete"


SHORT_RT = """\
name: rt
version: "1"
task: {trial_duration_s: 3, countdown_s: 0, rest_s: 0}
preferred_velocity: {duration_s: 2, discard_initial_s: 0.5}
blocks:
  - {kind: uncoupled, trials: 2, drop_first: false}
"""


@pytest.mark.parametrize("kill_at", [0.8] + [pytest.param(0.1 + 0.23 * i, marks=pytest.mark.slow)
                                     for i in range(10)])
def test_worker_killed_mid_trial_trial_incomplete_session_goes_on(tmp_path, kill_at):
    import threading

    p = tmp_path / "rt.yaml"
    p.write_text(SHORT_RT)
    r = new_session(p, RIG, "k1", tmp_path, 1, "", "realtime")
    r.worker_config.max_period_s = 0.5  # not a deadline test: tolerate rare VM stalls
    r.worker_config.max_late_per_1000 = 1000
    try:
        r.start_next()  # PREFERRED, real time, 2 s
        pid = r.device.proc.pid
        threading.Timer(kill_at, lambda: os.kill(pid, signal.SIGKILL)).start()
        res = r.start_next()
        assert res.outcome == "incomplete" and "worker" in res.fault
        assert r.state is State.FAULT
        rec = read_trial(res.path)
        attrs, ch = rec.attrs, rec.arrays
        assert attrs["outcome"] == "incomplete" and len(ch["t"]) < 3000
        r.reset()  # a new worker
        assert r.start_next().outcome == "complete" and r.state is State.DONE
    finally:
        r.close()


@pytest.mark.parametrize("state", list(State))
def test_every_action_in_every_state(runner, state):
    from exotrial.session.runner import ACTIONS

    runner.state = state
    runner._running = runner.s.plans[4] if state is State.RUNNING else None  # calibration
    runner.results.append(None) if state is not State.DONE else None
    for action, allowed in ACTIONS.items():
        reason = runner.check(action)
        if state not in allowed:
            assert reason and state.value in reason, (action, state)
            if action != "note":
                with pytest.raises(ActionRefused):
                    getattr(runner, action)()
    runner.results.clear()
    runner.state = State.READY
    runner._running = None


@pytest.mark.slow
@pytest.mark.parametrize("delay", [i * 0.037 for i in range(20)])
def test_sigkill_crash_loop(tmp_path, delay):
    test_sigkill_mid_session_leaves_completed_trials_readable(tmp_path, delay)


@pytest.mark.hazard("wrong-ic")
def test_required_trial_stopped_is_run_again_not_skipped(tmp_path):
    """Defect: STOP during PREFERRED #1, Reset, Start next ran UNCOUPLED #1 without Omega_ref.
    The STOP comes 0.3 s after Start, while the worker is still starting: found here, it went
    to a second worker started beside the first, and the trial ran to the end."""
    import threading

    from exotrial.session.runner import ActionRefused, State
    from exotrial.session.setup import new_session
    from tests.conftest import DEMO_PROTOCOL, ROOT

    r = new_session(DEMO_PROTOCOL, ROOT / "rigs/sim.yaml", "req01", tmp_path, 3, clock="realtime")
    try:
        r.worker_config.max_period_s, r.worker_config.max_late_per_1000 = 0.5, 1000
        r.listeners.append(lambda what, info: what == "trial_started"
                           and threading.Timer(0.3, r.stop).start())
        res = r.start_next()  # PREFERRED #1, stopped 0.3 s in
        assert res.fault and res.outcome in ("refused", "aborted") and r.state is State.FAULT
        r.listeners.clear()
        r.reset()
        assert r.s.plans[r.next_index].label == "PREFERRED #1"  # required: it is next again
        with pytest.raises(ActionRefused, match="cannot be skipped"):
            r.skip()
        r.next_index = 1  # even if forced past it, a sprint trial refuses without Omega_ref
        assert "needs Omega_ref" in r.check("start_next")
    finally:
        r.close()


def test_headless_fault_in_preferred_stops_cleanly_and_stays_resumable(tmp_path):
    """Defect: a fault in the preferred-velocity trial ended exotrial-run in a traceback. Now it
    runs again (it is required), and three faults in a row stop the session, resumable."""
    from exotrial.session.setup import new_session, resume_session
    from tests.conftest import DEMO_PROTOCOL, ROOT

    r = new_session(DEMO_PROTOCOL, ROOT / "rigs/sim.yaml", "f1", tmp_path, 1)
    r.worker_config.inject = {"sensor_fault": "full_scale", "sensor_at_s": 0.2}
    with pytest.raises(ActionRefused, match="PREFERRED #1 ended in a fault 3 times in a row"):
        r.run_all()
    assert [x.plan.label for x in r.results] == ["PREFERRED #1"] * 3
    assert all(x.outcome == "aborted" and x.path.exists() for x in r.results)  # every run kept
    assert [x.path.name for x in r.results] == ["trial-0000-PREFERRED-1.h5",
                                               "trial-0000-PREFERRED-1-a2.h5",
                                               "trial-0000-PREFERRED-1-a3.h5"]
    again = resume_session(r.s.store.folder)
    assert again.s.plans[again.next_index].label == "PREFERRED #1"
    again.close()


def test_cli_says_why_a_session_stopped_and_exits_3(tmp_path, capsys, monkeypatch):
    from exotrial.cli import run as cli
    from exotrial.session import runner as runner_mod
    from tests.conftest import DEMO_PROTOCOL

    def refuse(self):
        raise ActionRefused("PREFERRED #1 ended in a fault 3 times in a row (last: x)")

    monkeypatch.setattr(runner_mod.SessionRunner, "run_all", refuse)
    code = cli.main(["--protocol", str(DEMO_PROTOCOL), "--subject", "c3", "--out",
                     str(tmp_path)])
    err = capsys.readouterr().err
    assert code == 3 and "session stopped: PREFERRED #1 ended in a fault" in err
    assert "--resume" in err and "Traceback" not in err


@pytest.fixture
def small_volume(tmp_path):
    """A 40 MB tmpfs of the test's own (root only; skipped where mounting is refused)."""
    vol = tmp_path / "vol"
    vol.mkdir()
    done = subprocess.run(["mount", "-t", "tmpfs", "-o", "size=40m", "tmpfs", str(vol)],
                          capture_output=True)
    if done.returncode != 0:
        pytest.skip(f"cannot mount a tmpfs here: {done.stderr.decode().strip()}")
    yield vol
    subprocess.run(["umount", "-l", str(vol)], check=False)


@pytest.mark.hazard("data-loss")
def test_a_disk_that_fills_during_a_trial_loses_no_trial(small_volume, monkeypatch):
    """The issue's case on a real small filesystem: another program fills it while BASELINE
    runs; that trial is kept, the session stops resumable; with space freed, --resume writes it
    (with its original timestamps) first and the session completes."""
    from exotrial.storage import spill
    from exotrial.storage import store as store_mod

    monkeypatch.setattr(store_mod, "MIN_FREE_BYTES", 1024 * 1024)  # the 40 MB volume starts
    r = new_session(DEMO_PROTOCOL, RIG, "full1", small_volume, 1)
    filler = small_volume / "other-program.bin"

    def fill(what, info):  # the other program, while BASELINE runs
        if what == "trial_started" and info["plan"] == "BASELINE #1":
            with open(filler, "wb") as f, contextlib.suppress(OSError):
                while shutil.disk_usage(small_volume).free > 300_000:
                    f.write(b"\0" * 65536)
                    f.flush()

    r.listeners.append(fill)
    with pytest.raises(ActionRefused):
        r.run_all()
    folder = r.s.store.folder
    kept = [x for x in r.results if x.outcome == "kept"]
    assert [x.plan.label for x in kept] == ["BASELINE #1"] and "No space left" in kept[0].fault
    (spilled,) = spill.waiting(folder)
    started_at = spill.load(spilled)[3]["started_at"]
    assert not list(folder.glob("*BASELINE*.h5"))
    filler.unlink()  # space is freed
    again = resume_session(folder)
    baseline = next(folder.glob("trial-*-BASELINE-1.h5"))
    assert read_trial(baseline).attrs["started_at"] == started_at and not spill.waiting(folder)
    again.run_all()
    m = open_session(folder).manifest
    assert [t["seq"] for t in m["trials"]] == list(range(len(again.s.plans)))
    assert all(t["outcome"] == "complete" for t in m["trials"])


def test_the_log_tells_what_happened_who_did_it_and_when(tmp_path):
    """The issue's audit: a fault, a reset, a note, a STOP and a refused start rebuilt in
    order from session.log.jsonl, with their times and the operator."""
    import datetime as dt

    r = new_session(DEMO_PROTOCOL, RIG, "log1", tmp_path, 1, operator="op7")
    r.worker_config.inject = {"sensor_fault": "full_scale", "sensor_at_s": 1.0}
    r.start_next()  # PREFERRED faults (the torque sensor at full scale)
    r.reset()
    r.note("strap adjusted")
    r.stop()
    with pytest.raises(ActionRefused):
        r.start_next()  # refused: not allowed while FAULT
    r.reset()
    r.close()
    log = read_session(r.s.store.folder).log
    steps = [(e, d.get("action", "")) for e, d in zip(log.event, log.data, strict=True)
             if e in ("command", "fault", "refused", "note", "trial_started", "trial_ended")]
    assert steps == [("command", "start_next"), ("trial_started", ""), ("fault", ""),
                     ("trial_ended", ""), ("command", "reset"), ("note", ""), ("command", "stop"),
                     ("fault", ""), ("command", "start_next"), ("refused", "start_next"),
                     ("command", "reset")]
    faults = log[log.event == "fault"]
    assert "sensor value out of range" in faults.message.iloc[0]
    assert faults.message.iloc[1] == "FAULT: operator stop"
    assert set(log.operator) == {"op7"} and set(log.source) == {"headless"}
    assert log.mono_s.is_monotonic_increasing
    times = [dt.datetime.fromisoformat(t) for t in log.time]
    assert all(t.tzinfo is not None for t in times) and times == sorted(times)
    assert log[log.event == "note"].data.iloc[0]["text"] == "strap adjusted"
    ends = [d for e, d in zip(log.event, log.data, strict=True) if e == "rig"]
    assert ends[0]["at"] == "trial start" and ends[1]["at"] == "trial end" and ends[1]["fault"]
    assert log[log.event == "trial_ended"].trial.iloc[0] == 0


def test_resume_names_the_sessions_own_subject(tmp_path, capsys, monkeypatch):
    from exotrial.cli import run as cli
    from exotrial.session import runner as runner_mod

    r = new_session(DEMO_PROTOCOL, RIG, "full2", tmp_path, 1)
    r.close()

    def refuse(self):
        raise ActionRefused("interrupted")

    monkeypatch.setattr(runner_mod.SessionRunner, "run_all", refuse)
    assert cli.main(["--resume", str(r.s.store.folder)]) == 3
    err = capsys.readouterr().err
    assert "full2: session stopped: interrupted" in err and "sim01" not in err


def test_a_subject_who_misses_the_target_in_the_first_block_is_warned_of(tmp_path,
                                                                         monkeypatch):
    """Issue 31's protocol check: when the first sprint block's trials mostly miss the
    target, the log (and so the operator window and the terminal) warn that Omega_ref may be
    too high for this person; said once."""
    from exotrial.session import runner as runner_mod

    monkeypatch.setattr(runner_mod, "time_to_zero_error", lambda t, e: None)  # never caught
    r = new_session(DEMO_PROTOCOL, RIG, "miss1", tmp_path, 1)
    r.run_all()
    log = read_session(r.s.store.folder).log
    warned = log[log.event == "warning"]
    assert len(warned) == 1 and warned.level.iloc[0] == "WARNING"
    assert "caught in 0 of 1 sprint trials of the first block" in warned.message.iloc[0]
    assert "may be too high for this subject" in warned.message.iloc[0]
