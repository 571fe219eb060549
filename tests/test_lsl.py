"""Lab Streaming Layer (exotrial/lsl): the loopback configuration in force, exotrial's outlets
recorded LabRecorder-style into XDF, the simulated amplifier recorded into every trial, the
NWB export of it, and each bad stream named in one line before the trial."""

import os
import socket
import time
from pathlib import Path

import numpy as np
import pylsl
import pytest

from exotrial.device.lsl_settings import StreamEntry
from exotrial.lsl.inlets import StreamInlet, StreamProblem, TrialRecording, find
from exotrial.session.setup import new_session
from exotrial.storage import read_session
from tests.conftest import DEMO_PROTOCOL, LSL_CONFIG, ROOT


def _own_sockets() -> list[tuple[str, str, str]]:
    """(kind, local address, remote address) of every socket this process holds (/proc)."""
    inodes = set()
    for fd in os.listdir("/proc/self/fd"):
        try:
            link = os.readlink(f"/proc/self/fd/{fd}")
        except OSError:
            continue
        if link.startswith("socket:["):
            inodes.add(link[8:-1])
    out = []
    for kind in ("tcp", "udp", "tcp6", "udp6"):
        for line in Path(f"/proc/self/net/{kind}").read_text().splitlines()[1:]:
            f = line.split()
            if f[9] in inodes:
                out.append((kind, f[1], f[2]))
    return out


def _address(hex_addr: str) -> str:
    ip, _, port = hex_addr.partition(":")
    return f"{socket.inet_ntoa(bytes.fromhex(ip)[::-1])}:{int(port, 16)}"


def test_the_loopback_config_is_in_force():
    """The tests' lsl_api.cfg is what liblsl loaded: no IPv6 socket (liblsl's default opens
    them), and every socket that talks to a peer talks to 127.0.0.1. (liblsl binds its
    outlets' data ports on every IPv4 interface whatever the config: they only answer.)"""
    assert os.environ.get("LSLAPICFG") == str(LSL_CONFIG) and LSL_CONFIG.is_file()
    text = LSL_CONFIG.read_text()
    for line in ("IPv6 = disable", "ResolveScope = machine", "MachineAddresses = {127.0.0.1}",
                 "ListenAddress = 127.0.0.1", "KnownPeers = {127.0.0.1}"):
        assert line in text
    before = set(_own_sockets())
    info = pylsl.StreamInfo("cfg-probe", "Probe", 1, 10.0, pylsl.cf_float32, "cfg-probe-1")
    outlet = pylsl.StreamOutlet(info)
    assert pylsl.resolve_byprop("source_id", "cfg-probe-1", timeout=5.0)
    new = set(_own_sockets()) - before
    assert new, "the outlet opened no socket this test can see"
    assert not [s for s in new if s[0].endswith("6")], f"IPv6 sockets: {new}"
    peers = [_address(r) for _, _, r in new if not _address(r).startswith("0.0.0.0:")]
    wrong = [p for p in peers if not p.startswith("127.0.0.1:")]
    assert not wrong, f"LSL sockets talking off this machine: {wrong}"
    bound = [_address(a) for _, a, _ in new]
    assert all(a.startswith(("127.0.0.1:", "0.0.0.0:")) for a in bound), bound
    del outlet


def _recorder_beside(prefix: str, path: Path):
    """Record the session's streams into ``path`` as a lab would, beside it: with LabRecorder
    itself (LSL's recorder, its ``labrecorder`` wheel: the C++ recording class behind
    LabRecorderCLI) where that wheel installs (CPython 3.11-3.12; CI requires it), else with
    tests/xdf_writer.py's LabRecorder-style writer. Returns (which, stop)."""
    try:
        import labrecorder
    except ImportError:
        if os.environ.get("CI_LABRECORDER_REQUIRED"):
            raise
        from tests.xdf_writer import XdfRecorder

        writer = XdfRecorder(prefix, expect=3)
        return "xdf_writer", lambda: writer.stop(path)
    found = pylsl.resolve_bypred(f"starts-with(source_id, '{prefix}')", minimum=3,
                                 timeout=20.0)  # channels, markers, the simulated truth
    return "LabRecorder", labrecorder.Recording(str(path), found).stop


@pytest.fixture(scope="module")
def emg_session(tmp_path_factory):
    """A demo session on the bundled EMG rig, with LabRecorder recording beside it."""
    out = tmp_path_factory.mktemp("emg")
    runner = new_session(DEMO_PROTOCOL, "sim-emg", "e1", out / "data", seed=3)
    recorder, stop = _recorder_beside(f"exotrial-e1-{runner.s.store.folder.name}",
                                      out / "beside.xdf")
    warnings = []
    runner.listeners.append(lambda what, info: warnings.append(info) if what == "warning"
                            else None)
    try:
        results = runner.run_all()
        time.sleep(1.0)  # the recorder pulls the last chunks before the outlets go
        sockets = _own_sockets()  # LabRecorder's own liblsl's too, while it records
    finally:
        stop()
        runner.close()
    return {"folder": runner.s.store.folder, "results": results, "xdf": out / "beside.xdf",
            "out": out, "recorder": recorder, "sockets": sockets}


def test_a_demo_session_on_the_emg_rig_records_emg_into_every_trial(emg_session):
    assert [r.outcome for r in emg_session["results"]] == ["complete"] * 7
    rs = read_session(emg_session["folder"])
    for st in rs.trials:
        emg = st.trial.streams["exotrial-sim-emg"]
        t_end = st.trial.arrays["t"][-1]
        assert emg.labels == ["BF", "VL"] and emg.rate_hz == 2000.0 and emg.type == "EMG"
        assert emg.data.shape == (len(emg.t), 2) and not emg.stopped
        assert emg.t[0] <= 0.001 and emg.t[-1] >= t_end - 0.001  # the whole trial
        assert np.all(np.diff(emg.t) > 0)
        assert abs(np.median(np.diff(emg.t)) - 0.0005) < 1e-6
        # the offset to the trial clock is known within 1 ms on one machine
        assert abs(emg.attrs["clock_offset_s"]) < 1e-3
        assert emg.attrs["clock_offset_uncertainty_s"] < 1e-3
        # the EMG follows the simulated subject's activation (its envelope, not noise)
        from exotrial.analysis.emg import envelope
        env = envelope(emg.channel("VL"), 2000.0)
        a_ext = np.interp(emg.t, st.trial.arrays["t"], st.trial.arrays["a_ext"])
        assert np.corrcoef(env, a_ext)[0, 1] > 0.5


def test_the_xdf_recorded_beside_the_session_holds_exotrials_streams_and_markers(emg_session):
    import pyxdf

    streams, header = pyxdf.load_xdf(str(emg_session["xdf"]), synchronize_clocks=False,
                                     dejitter_timestamps=False)
    by_type = {s["info"]["type"][0]: s for s in streams}
    assert set(by_type) == {"exotrial", "Markers", "exotrial-simtruth"}
    ch = by_type["exotrial"]
    assert int(ch["info"]["channel_count"][0]) == 8 and ch["time_series"].shape[1] == 8
    assert "e1" in ch["info"]["name"][0] and "e1" in ch["info"]["source_id"][0]
    assert len(ch["time_series"]) > 7 * 7000  # every trial's samples (~60 000)
    if emg_session["recorder"] == "LabRecorder" or os.environ.get("CI_LABRECORDER_REQUIRED"):
        assert emg_session["recorder"] == "LabRecorder"
        assert header["info"]["version"] == ["1.0"]
    # the recorder's liblsl (LabRecorder's wheel has its own) kept to the loopback config too:
    # without it liblsl opens IPv6 sockets (test_the_loopback_config_is_in_force)
    sockets = emg_session["sockets"]
    assert sockets and not [x for x in sockets if x[0].endswith("6")], sockets
    assert {_address(r).split(":")[0] for _, _, r in sockets} <= {"0.0.0.0", "127.0.0.1"}
    for stream in streams:  # the clock offsets a recorder measures for every stream
        assert len(stream["clock_times"]) >= 1 and abs(stream["clock_values"][0]) < 1e-3
    markers = [m[0] for m in by_type["Markers"]["time_series"]]
    assert sum(m.startswith("trial_start") for m in markers) == 7
    assert sum(m.startswith("trial_end") for m in markers) == 7
    assert any("ASSIST #2" in m for m in markers)
    assert any(m.startswith("calibrated") for m in markers)


def test_the_nwb_export_holds_the_emg_with_its_electrodes(emg_session, tmp_path):
    from nwbinspector import Importance, inspect_nwbfile
    from pynwb import NWBHDF5IO

    from exotrial.export import export_session

    path = export_session(read_session(emg_session["folder"]), "nwb", tmp_path)
    with NWBHDF5IO(str(path), "r") as io:
        f = io.read()
        es = f.acquisition["exotrial-sim-emg"]
        assert type(es).__name__ == "ElectricalSeries" and es.data.shape[1] == 2
        assert len(es.timestamps) == es.data.shape[0]
        table = es.electrodes.table.to_dataframe()
        assert list(table["label"]) == ["BF", "VL"]
        assert "vastus lateralis" in table["location"].iloc[1]
    bad = [m for m in inspect_nwbfile(nwbfile_path=str(path))
           if m.importance in (Importance.CRITICAL, Importance.BEST_PRACTICE_VIOLATION,
                               Importance.ERROR)]
    assert not bad, [f"{m.check_function_name}: {m.message}" for m in bad]


def test_the_analysis_reports_work_and_activation_against_negative_damping_work(emg_session):
    import json

    from exotrial.cli.analyze import main as analyze

    out = emg_session["out"] / "ana"
    assert analyze([str(emg_session["folder"]), "--out", str(out)]) == 0
    s = json.loads((out / "summary.json").read_text())
    assert s["work"]["W_nd"]["ASSIST"]["mean"] > 0 == s["work"]["W_nd"]["BASELINE"]["mean"]
    assert s["work"]["W_mus"]["ASSIST"]["n"] == 1 and "W_exo" in s["work"]
    avw = s["activation_vs_work"]["per_subject"]["e1"]
    assert avw["n"] >= 3 and np.isfinite(avw["slope"])
    html = (out / "report.html").read_text()
    assert "Muscle activation against negative-damping work: slope" in html
    assert (out / "fig15_activation_work.png").stat().st_size > 5000
    import pandas as pd
    trials = pd.read_csv(out / "trials.csv")
    coupled = trials[trials["condition"].isin(["BASELINE", "ASSIST"])]
    assert coupled["cci"].between(0, 100).all() and coupled["act"].gt(0).all()


# ---- bad streams: one line each, before the trial --------------------------------------------
def _outlet(name, kind="EMG", channels=2, rate=2000.0, source="src", labels=("BF", "VL")):
    info = pylsl.StreamInfo(name, kind, channels, rate, pylsl.cf_float32, source)
    chans = info.desc().append_child("channels")
    for label in labels:
        chans.append_child("channel").append_child_value("label", label)
    return pylsl.StreamOutlet(info)


def _one_line(e: StreamProblem) -> str:
    text = str(e)
    assert "\n" not in text and "Traceback" not in text
    return text


def test_a_stream_that_is_not_there_is_named():
    with pytest.raises(StreamProblem) as e:
        find(StreamEntry(type="EMG", name="Trigno-absent"), timeout=0.4)
    assert "EMG 'Trigno-absent': not found" in _one_line(e.value)


def test_a_stream_with_another_count_or_rate_is_named():
    keep = _outlet("amp-wrong", channels=3, rate=1000.0, labels=("a", "b", "c"))
    with pytest.raises(StreamProblem) as e:
        find(StreamEntry(type="EMG", name="amp-wrong", channels=2, rate_hz=2000.0), 5.0)
    line = _one_line(e.value)
    assert "3 channels, expected 2" in line and "1000 Hz, expected 2000 Hz" in line
    del keep


def test_two_streams_matching_one_entry_are_named():
    keep = [_outlet("amp-twice", source="one"), _outlet("amp-twice", source="two")]
    time.sleep(0.3)
    with pytest.raises(StreamProblem) as e:
        find(StreamEntry(type="EMG", name="amp-twice"), 5.0)
    line = _one_line(e.value)
    assert "2 streams match" in line and "one@" in line and "two@" in line
    assert isinstance(find(StreamEntry(type="EMG", name="amp-twice", source_id="two"), 5.0)
                      .info().source_id(), str)
    del keep


def test_a_session_refuses_the_trial_when_a_recorded_stream_is_missing(tmp_path, capsys):
    from exotrial.cli.run import main as run

    rig = tmp_path / "rig.yaml"
    rig.write_text((ROOT / "rigs" / "sim.yaml").read_text() +
                   "lsl:\n  record: [{type: EMG, name: NotStreaming}]\n  resolve_timeout_s: 0.3\n")
    code = run(["--protocol", "demo", "--rig", str(rig), "--out", str(tmp_path / "d")])
    out = capsys.readouterr()
    assert code != 0 and "Traceback" not in out.err + out.out
    assert "LSL EMG 'NotStreaming': not found on the network" in out.out + out.err


def test_a_stream_that_stops_mid_trial_is_marked_and_the_operator_told():
    outlet = _outlet("amp-dies", source="dies")
    inlet = StreamInlet(StreamEntry(type="EMG", name="amp-dies"),
                        find(StreamEntry(type="EMG", name="amp-dies"), 5.0))
    told = []
    rec = TrialRecording([inlet], stall_s=0.2, stopped=lambda e, s: told.append((e.label, s)))
    rec.start()
    clock0 = pylsl.local_clock()
    for _ in range(20):  # 0.2 s of samples, then the amplifier's app dies
        outlet.push_chunk(np.zeros((20, 2), np.float32))
        time.sleep(0.01)
    del outlet
    time.sleep(0.6)
    (record,) = rec.finish(clock0, t_end=pylsl.local_clock() - clock0)
    assert told and told[0][0] == "EMG 'amp-dies'"
    assert record.stopped and 0.1 < record.attrs["stopped_at_s"] < 0.5
    assert len(record.t) > 300  # what it sent before it stopped is kept


# ---- in real time ----------------------------------------------------------------------------
def _short_protocol(folder: Path, seconds: float = 3.0) -> Path:
    """The demo protocol, its first trial (preferred velocity) ``seconds`` long, no countdown."""
    import yaml

    p = yaml.safe_load(DEMO_PROTOCOL.read_text())
    p["preferred_velocity"].update(duration_s=seconds, discard_initial_s=1.0)
    p["task"]["countdown_s"] = p["task"]["rest_s"] = 0.0
    out = folder / "short.yaml"
    out.write_text(yaml.safe_dump(p))
    return out


def _completed_or_safely_stopped(result, tr) -> bool:
    """A real-time trial on a loaded machine: complete, or stopped by the deadline trip at
    zero torque with what ran kept (conftest.assert_completed_or_safely_stopped's rule)."""
    if result.outcome == "complete":
        return True
    assert "deadline" in str(tr.attrs.get("fault", "")).lower(), tr.attrs.get("fault")
    assert tr.arrays["tau_cmd"][-1] == 0.0
    return False


def test_a_stream_that_dies_mid_trial_is_marked_the_trial_kept_and_the_operator_told(tmp_path):
    import threading

    from exotrial.channels import CH
    from exotrial.storage import read_trial

    rig = tmp_path / "rig.yaml"
    rig.write_text((ROOT / "rigs" / "sim.yaml").read_text() + "lsl:\n  record: [{type: EMG, "
                   "name: amp-mortal, channels: 2}]\n  stall_s: 0.3\n  resolve_timeout_s: 0.3\n")
    alive, outlets = threading.Event(), [_outlet("amp-mortal", source="mortal")]
    alive.set()

    def amplifier() -> None:  # the lab's app: streams until it dies
        while alive.is_set():
            outlets[0].push_chunk(np.ones((20, 2), np.float32))
            time.sleep(0.01)
        outlets.clear()  # gone from the network

    threading.Thread(target=amplifier, daemon=True).start()
    runner = new_session(_short_protocol(tmp_path), rig, "die1", tmp_path / "d", seed=3,
                         clock="realtime")
    # not a deadline test: a loaded machine's late periods must not stop the trial before
    # the app dies (the deadline trip's own tests are test_worker's)
    runner.worker_config.max_period_s, runner.worker_config.max_late_per_1000 = 0.5, 1000
    warnings: list[str] = []

    def listen(what, info):
        if what == "warning":
            warnings.append(info["message"])

    def one_second_in(rows):  # the trial's own clock: the app dies 1 s into the trial
        if rows[-1, CH["t"]] > 1.0:
            alive.clear()

    runner.listeners.append(listen)
    runner.live.append(one_second_in)
    try:
        result = runner.start_next()
        assert result.path is not None, result.fault
        tr = read_trial(result.path)
        if _completed_or_safely_stopped(result, tr):
            assert tr.arrays["t"][-1] > 2.9  # the loop went on to the trial's end
        record = tr.streams["amp-mortal"]
        assert record.stopped and 0.5 < record.attrs["stopped_at_s"] < 1.8
        told = [w for w in warnings if "amp-mortal" in w]
        assert told and "stopped mid-trial" in told[0] and "\n" not in told[0]
        assert runner.lsl.summary() == "outlets off; EMG 'amp-mortal': stopped in the last trial"
        time.sleep(1.0)
        line = runner.lsl.check()  # before the next trial: missing, in one line
        assert "EMG 'amp-mortal': not found" in line and "\n" not in line
        assert runner.lsl.summary().endswith("EMG 'amp-mortal': not found yet (looked for "
                                             "before each trial)")
    finally:
        runner.close()


# ---- the recorded streams in the file, a spill file and the NWB export -----------------------
def _mocap(n=50):
    from exotrial.storage.streams import StreamRecord

    return StreamRecord(name="Qualisys", type="Mocap", source_id="qtm-1", rate_hz=100.0,
                        labels=["knee_x", "knee_y", "knee_z"], unit="m",
                        t=np.arange(n) / 100.0, data=np.random.default_rng(1).normal(
                            size=(n, 3)).astype(np.float32),
                        attrs={"clock_offset_s": 1e-4, "clock_offset_uncertainty_s": 2e-5,
                               "stopped_at_s": float("nan")})


def test_a_stream_survives_a_spill_file_as_it_went_in(tmp_path, monkeypatch):
    from exotrial.storage import spill

    monkeypatch.setenv("EXOTRIAL_SPILL_DIR", str(tmp_path / "spill"))
    s = _mocap()
    path = spill.keep(tmp_path / "sess", "trial-0001-X-1.h5", {"seq": 1}, (("t", "s"),),
                      np.zeros((3, 1)), {"dt": 1e-3}, [], [s])
    *_, streams = spill.load(path)
    (back,) = streams
    meta, meta_in = back.meta(), s.meta()
    assert np.isnan(meta["attrs"].pop("stopped_at_s")) and np.isnan(meta_in["attrs"].pop(
        "stopped_at_s"))  # NaN: it never stopped
    assert meta == meta_in and np.array_equal(back.data, s.data)
    assert np.array_equal(back.t, s.t) and not back.stopped


def test_a_motion_capture_stream_is_a_timeseries_in_the_nwb_export(emg_session, tmp_path):
    import shutil

    import h5py
    from pynwb import NWBHDF5IO

    from exotrial.export import export_session
    from exotrial.storage.streams import write_streams

    folder = tmp_path / emg_session["folder"].name
    shutil.copytree(emg_session["folder"], folder)
    first = sorted(folder.glob("trial-*.h5"))[0]
    with h5py.File(first, "a") as f:  # as a rig file that also records motion capture makes it
        streams = f["streams"]
        g = streams.create_group("Qualisys")
        tmp = h5py.File(tmp_path / "x.h5", "w")
        write_streams(tmp, [_mocap()], {})
        for k in ("t", "data"):
            g.create_dataset(k, data=tmp["streams/Qualisys"][k][()])
        g.attrs["meta"] = tmp["streams/Qualisys"].attrs["meta"]
        tmp.close()
    rs = read_session(folder)
    assert rs.trials[0].trial.streams["Qualisys"].channel("knee_y").shape == (50,)
    path = export_session(rs, "nwb", tmp_path / "nwb")
    with NWBHDF5IO(str(path), "r") as io:
        ts = io.read().acquisition["Qualisys"]
        assert type(ts).__name__ == "TimeSeries" and ts.unit == "m"
        assert ts.data.shape == (50, 3) and "knee_x" in ts.comments


# ---- which liblsl configuration a session runs with ------------------------------------------
@pytest.mark.parametrize("lab_has", ["nothing", "LSLAPICFG", "a file in the working folder",
                                     "a file in its home"])
def test_the_labs_lsl_configuration_is_kept_and_without_one_liblsl_logs_only_warnings(
        tmp_path, monkeypatch, lab_has):
    """liblsl's own order of search decides; only where it would find nothing does exotrial
    point it at its quiet defaults (liblsl's INFO lines had cluttered exotrial-run's output).
    No stream is made here: the lab's (default, multicast) network is not touched."""
    import configparser

    from exotrial.lsl import config

    monkeypatch.delenv("LSLAPICFG", raising=False)
    home, work = tmp_path / "home", tmp_path / "work"
    work.mkdir()
    (home / "lsl_api").mkdir(parents=True)
    monkeypatch.setenv("HOME", str(home))
    monkeypatch.chdir(work)
    monkeypatch.setattr(config, "Path", _no_etc(config.Path))
    expected = config.QUIET
    if lab_has == "LSLAPICFG":
        expected = tmp_path / "lab.cfg"
        monkeypatch.setenv("LSLAPICFG", str(expected))
    elif lab_has == "a file in the working folder":
        expected = work / "lsl_api.cfg"
    elif lab_has == "a file in its home":
        expected = home / "lsl_api" / "lsl_api.cfg"
    if expected != config.QUIET:
        expected.write_text("[lab]\nSessionID = kneelab\n")
    assert config.use_lab_config_or_quiet_defaults() == expected
    assert (os.environ.get("LSLAPICFG") == str(expected)) == (lab_has in ("nothing", "LSLAPICFG"))
    quiet = configparser.ConfigParser(inline_comment_prefixes=(";",))
    quiet.read(config.QUIET)
    assert quiet.sections() == ["log"] and quiet["log"]["level"] == "-1"  # WARNING


def _no_etc(path_type):
    """``Path`` as the config module sees it, with no /etc/lsl_api/lsl_api.cfg on this machine
    whatever is there."""
    class P(type(path_type())):
        def is_file(self):
            return not str(self).startswith("/etc/lsl_api") and super().is_file()
    return P
