"""`exotrial-run --check` and `--schema`: exit codes and output."""

import json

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


def test_schema_is_committed_and_in_sync(capsys):
    assert main(["--schema"]) == 0
    printed = json.loads(capsys.readouterr().out)
    committed = json.loads((PROTOCOLS / "protocol.schema.json").read_text())
    assert printed == committed == protocol_schema(), (
        "protocols/protocol.schema.json is stale: run `exotrial-run --schema > "
        "protocols/protocol.schema.json`")
