"""`exotrial-run --check` and `--schema`: exit codes and output."""

import json

import pytest

from exotrial.cli.run import main
from exotrial.protocol import protocol_schema
from tests.conftest import DEMO_PROTOCOL, PAPER_PROTOCOL, PROTOCOLS


def test_check_valid_files(capsys):
    assert main(["--check", str(PAPER_PROTOCOL), str(DEMO_PROTOCOL)]) == 0
    out = capsys.readouterr().out
    assert "29 trials" in out and "catch #4 ic_off_window, #8 ic_off_window, #11 ic_off" in out


def test_check_invalid_file(capsys, write):
    bad = write('name: t\nversion: "1"\nblocks:\n  - kind: baseline\n    trails: 2\n')
    assert main(["--check", str(PAPER_PROTOCOL), str(bad)]) == 1
    out = capsys.readouterr().out
    assert f"{bad}:5:5: blocks[0].trails: unknown key `trails`" in out


def test_check_usage_errors(capsys, tmp_path):
    assert main(["--check", str(tmp_path / "missing.yaml")]) == 2
    assert main([]) == 2


def test_the_help_names_every_bundled_protocol_and_rig(capsys):
    from exotrial.protocol.bundled import bundled_names

    with pytest.raises(SystemExit):
        main(["--help"])
    text = " ".join(capsys.readouterr().out.split())  # argparse's folding undone
    for name in bundled_names("protocols") + bundled_names("rigs"):
        assert name in text.replace("- ", "-"), name
    assert "sim-emg" in bundled_names("rigs")


def test_schema_is_committed_and_in_sync(capsys):
    assert main(["--schema"]) == 0
    printed = json.loads(capsys.readouterr().out)
    committed = json.loads((PROTOCOLS / "protocol.schema.json").read_text())
    assert printed == committed == protocol_schema(), (
        "protocols/protocol.schema.json is stale: run `exotrial-run --schema > "
        "protocols/protocol.schema.json`")


def test_progress_in_a_log_is_one_plain_line_per_trial(tmp_path):
    """Defect: redirected to a file, the progress became one line of carriage-return frames."""
    import subprocess
    import sys

    out = subprocess.run([sys.executable, "-m", "exotrial.cli.run", "--protocol", "demo",
                          "--subject", "p1", "--out", str(tmp_path)], capture_output=True,
                         text=True, timeout=240)
    assert out.returncode == 0, out.stderr
    assert "\r" not in out.stdout
    trial_lines = [ln for ln in out.stdout.splitlines() if "/7 " in ln]
    assert len(trial_lines) == 7 and trial_lines[-1].split()[0] == "7/7"
    ana = subprocess.run([sys.executable, "-m", "exotrial.cli.analyze", str(tmp_path),
                          "--out", str(tmp_path / "A")], capture_output=True, text=True,
                         timeout=240)
    assert ana.returncode == 0, ana.stderr
    assert "\r" not in ana.stdout
    assert sum(ln.startswith(tuple(f"{i}/7 " for i in range(1, 8)))
               for ln in ana.stdout.splitlines()) == 7


def test_a_rig_that_cannot_be_reached_is_one_line_and_leaves_no_session(tmp_path):
    """exotrial-run against the CAN example rig with no can0 here: one line naming the rig
    file, what failed and what to check; no traceback; no session folder."""
    import subprocess
    import sys

    out = subprocess.run([sys.executable, "-m", "exotrial.cli.run", "--protocol", "demo",
                          "--rig", "can-example", "--subject", "x1", "--out", str(tmp_path)],
                         capture_output=True, text=True, timeout=120, cwd=tmp_path)
    assert out.returncode == 1, out.stderr
    lines = out.stderr.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in out.stderr, out.stderr
    assert lines[0].startswith("exotrial-run: rig ") and "can-example.yaml" in lines[0]
    assert "CAN interface socketcan:can0 cannot be opened" in lines[0]
    assert "check" in lines[0] or "sudo ip link" in lines[0]
    assert sorted(p.name for p in tmp_path.iterdir()) == []


@pytest.mark.slow  # ~75 s of trials at the real-time clock
def test_demo_in_real_time_over_can_sim_completes_every_trial(tmp_path, capsys):
    """Issue 12's check: the whole demo protocol over can_sim (the CAN code, the simulated
    drive's strict rules, its heartbeat consumer) at the real-time clock, every trial complete."""
    from exotrial.storage.reader import read_session

    assert main(["--protocol", str(DEMO_PROTOCOL), "--rig", "can-sim", "--subject", "rt",
                 "--realtime", "--out", str(tmp_path)]) == 0
    session = read_session(next(tmp_path.rglob("session.json")).parent)
    statuses = [t.status for t in session.trials]
    assert len(statuses) == 7 and set(statuses) == {"complete"}, statuses
    assert "FAULT" not in capsys.readouterr().err


def test_check_tells_rig_files_by_their_content_and_locates_their_problems(capsys, tmp_path):
    rigs = sorted((PROTOCOLS.parent / "rigs").glob("*.yaml"))
    assert main(["--check", *map(str, rigs), str(PROTOCOLS / "demo.yaml")]) == 0
    out = capsys.readouterr().out
    assert out.count(": OK — rig ") == len(rigs) and ": OK — demo v" in out
    assert "backend can_sim" in out and "INVALID" not in out
    bad = tmp_path / "lab.yaml"  # no `backend:`: a rig file all the same, by its keys
    bad.write_text("name: lab\ndrive:\n  I_arm: -1\ncan:\n  node_id: 300\n")
    assert main(["--check", str(bad)]) == 1
    out = capsys.readouterr().out
    assert f"{bad}:3:10: drive.I_arm: Input should be greater than 0" in out
    assert f"{bad}:5:12: can.node_id" in out and "blocks" not in out  # not a protocol's errors


def test_rig_schema_is_committed_and_in_sync(capsys):
    from exotrial.device.rigfile import rig_schema

    assert main(["--schema", "rig"]) == 0
    printed = json.loads(capsys.readouterr().out)
    committed = json.loads((PROTOCOLS.parent / "rigs" / "rig.schema.json").read_text())
    assert printed == committed == rig_schema(), (
        "rigs/rig.schema.json is stale: run `exotrial-run --schema rig > rigs/rig.schema.json`")
    assert "commissioned" in committed["$defs"]["CanSettings"]["properties"]
    for rig in (PROTOCOLS.parent / "rigs").glob("*.yaml"):  # editors find it
        assert rig.read_text().startswith("# yaml-language-server: $schema=./rig.schema.json")
