"""Bundled protocols and rigs: found by name from any folder; exotrial-init makes editable
copies; resume uses the rig parameters the session recorded, not the file as it is now."""

import os
import subprocess
import sys

import pytest

from exotrial.cli.init import init_study
from exotrial.protocol import ProtocolError, load_protocol
from exotrial.protocol.bundled import bundled_dir, bundled_names, resolve
from tests.conftest import ROOT


def test_bundled_files_are_package_data_and_the_repo_links_show_them():
    assert bundled_names("protocols") == ["demo", "sprint-inertia-compensation"]
    assert bundled_names("rigs") == ["can-example", "can-sim", "can-sim-canopen-amplifier",
                                     "can-sim-dbc-imu", "can-sim-drive-analog",
                                     "can-sim-fault-reaction", "can-sim-serial-mti", "sim",
                                     "sim-emg"]
    assert (ROOT / "protocols").resolve() == bundled_dir("protocols").resolve()


def test_names_resolve_from_any_folder(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert resolve("protocols", "demo") == bundled_dir("protocols") / "demo.yaml"
    assert resolve("rigs", "sim.yaml") == bundled_dir("rigs") / "sim.yaml"
    assert load_protocol("demo").name == "demo"
    (tmp_path / "demo.yaml").write_text("not: a protocol\n")
    assert resolve("protocols", "demo.yaml").resolve() == tmp_path / "demo.yaml"  # a file wins


def test_a_missing_file_names_what_is_bundled(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    with pytest.raises(ProtocolError) as info:
        load_protocol("rigs/nothere.yaml")
    p = info.value.problems[0]
    assert "cannot open protocol file" in p.message and "demo" in p.hint


def test_init_writes_editable_copies_and_never_overwrites(tmp_path):
    written, kept = init_study(tmp_path / "study")
    names = sorted(p.name for p in written)
    assert "demo.yaml" in names and "protocol.schema.json" in names and "sim.yaml" in names
    assert not kept
    demo = tmp_path / "study" / "protocols" / "demo.yaml"
    assert demo.read_text().startswith("# yaml-language-server: $schema=./protocol.schema.json")
    demo.write_text(demo.read_text().replace("trials: 1", "trials: 2", 1))
    written, kept = init_study(tmp_path / "study")
    assert not written and demo in kept and "trials: 2" in demo.read_text()
    assert load_protocol(demo).blocks[0].trials == 2
    from exotrial.device.rigfile import load_rig

    for rig in (tmp_path / "study" / "rigs").glob("*.yaml"):  # each copy loads, EDS found
        load_rig(rig)


def test_run_from_another_folder_with_defaults(tmp_path):
    env = {**os.environ, "QT_QPA_PLATFORM": "offscreen"}
    out = subprocess.run([sys.executable, "-m", "exotrial.cli.run", "--protocol", "demo",
                          "--subject", "x1", "--out", "D"], cwd=tmp_path, env=env,
                         capture_output=True, text=True, timeout=240)
    assert out.returncode == 0, out.stderr
    assert len(list((tmp_path / "D" / "x1").glob("*/trial-*.h5"))) == 7


def test_resume_uses_the_recorded_rig(tmp_path):
    from exotrial.session.setup import RigChanged, new_session, resume_session

    rig = tmp_path / "rig.yaml"
    rig.write_text("name: mine\nbackend: sim\ndrive:\n  b_arm: 0.08\n")
    r = new_session("demo", rig, "r1", tmp_path / "D", 2)
    folder = r.s.store.folder
    r.close()
    rig.write_text("name: mine\nbackend: sim\ndrive:\n  b_arm: 0.30\n")  # edited afterwards
    again = resume_session(folder)
    assert again.s.rig.drive.b_arm == 0.08  # the parameters in effect when it started
    assert any("has changed since this session started" in n for n in again.notices)
    assert again.worker_config.drive.b_arm == 0.08
    with pytest.raises(RigChanged, match="a rig change is a new session"):
        resume_session(folder, rig=rig)
    same = tmp_path / "same.yaml"
    same.write_text("name: mine\nbackend: sim\ndrive:\n  b_arm: 0.08\n")
    assert resume_session(folder, rig=same).notices == []  # same parameters: allowed


@pytest.mark.slow
def test_non_editable_install_runs_from_another_folder(tmp_path):
    """`pip install .` (a wheel, not the source tree) into a fresh venv; from a folder outside
    the clone, exotrial-run on the bundled demo and exotrial-gui offscreen both exit 0."""
    venv = tmp_path / "venv"
    subprocess.run([sys.executable, "-m", "venv", str(venv)], check=True)
    subprocess.run([str(venv / "bin/pip"), "install", "-q", str(ROOT)], check=True, timeout=900)
    here = tmp_path / "elsewhere"
    here.mkdir()
    env = {k: v for k, v in os.environ.items() if k not in ("DISPLAY", "WAYLAND_DISPLAY")}
    run = subprocess.run([str(venv / "bin/exotrial-run"), "--protocol", "demo", "--out", "D"],
                         cwd=here, env=env, capture_output=True, text=True, timeout=300)
    assert run.returncode == 0, run.stderr
    gui = subprocess.run([str(venv / "bin/exotrial-gui"), "--fast", "--out", "G"], cwd=here,
                         env=env, capture_output=True, text=True, timeout=300)
    assert gui.returncode == 0, gui.stdout + gui.stderr
    assert len(list(here.glob("G/demo01/*/trial-*.h5"))) == 7
