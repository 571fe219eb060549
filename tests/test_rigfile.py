"""Rig files: the shipped ones load; bad ones are refused with located, fixable messages."""

import pytest

from exotrial.device.rigfile import load_rig
from exotrial.protocol import ProtocolError
from tests.conftest import ROOT


@pytest.mark.parametrize("name", ["sim.yaml", "can-example.yaml", "can-sim.yaml"])
def test_shipped_rig_files_load(name):
    rig = load_rig(ROOT / "rigs" / name)
    assert rig.backend in ("sim", "can", "can_sim")


@pytest.mark.parametrize("text,path,words", [
    ("backend: sim\ndrive:\n  I_arm: -1\n", "drive.I_arm", "greater than 0"),
    ("backend: sim\ndrvie: {}\n", "drvie", "did you mean `drive`"),
    ("backend: canbus\n", "backend", "Input should be"),
    ("backend: can\n", "", "needs a 'can:' section"),
    ("backend: can\ncan:\n  node_id: 300\n", "can.node_id", "less than or equal to 127"),
])
def test_bad_rig_files(write, text, path, words):
    with pytest.raises(ProtocolError) as info:
        load_rig(write(text, "rig.yaml"))
    p = info.value.problems[0]
    assert p.path == path and (words in p.message or words in p.hint), p
    assert p.line is not None and str(p).startswith(str(p.file))


def test_whole_session_over_the_can_code_path(tmp_path):
    from exotrial.session.setup import new_session
    from tests.conftest import DEMO_PROTOCOL

    r = new_session(DEMO_PROTOCOL, ROOT / "rigs/can-sim.yaml", "c1", tmp_path, 1)
    results = r.run_all()
    assert [x.outcome for x in results] == ["complete"] * 7
    assert r.I_c_calibrated is not None and r.I_c_calibrated < 0
