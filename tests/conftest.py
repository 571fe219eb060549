import os
from pathlib import Path

import pytest

os.environ.setdefault("QT_QPA_PLATFORM", "offscreen")

ROOT = Path(__file__).resolve().parents[1]
#: every LSL packet of the tests stays on 127.0.0.1 (tests/lsl_api.cfg; test_lsl.py checks it):
#: set before anything loads liblsl, and inherited by every process a test starts
LSL_CONFIG = ROOT / "tests" / "lsl_api.cfg"
os.environ["LSLAPICFG"] = str(LSL_CONFIG)
PROTOCOLS = ROOT / "protocols"
PAPER_PROTOCOL = PROTOCOLS / "sprint-inertia-compensation.yaml"
DEMO_PROTOCOL = PROTOCOLS / "demo.yaml"


@pytest.fixture
def write(tmp_path):
    """Write text (or bytes) to a file in tmp_path and return its path."""

    def _write(content, name="p.yaml"):
        p = tmp_path / name
        if isinstance(content, bytes):
            p.write_bytes(content)
        else:
            p.write_text(content, encoding="utf-8")
        return p

    return _write


@pytest.fixture(autouse=True)
def _own_settings(tmp_path_factory, monkeypatch):
    """QSettings (the GUI's remembered choices) and the spill folder of trials a full disk kept
    out in folders of the test's own, never ~/.config or ~/.cache."""
    monkeypatch.setenv("XDG_CONFIG_HOME", str(tmp_path_factory.mktemp("config")))
    monkeypatch.setenv("EXOTRIAL_SPILL_DIR", str(tmp_path_factory.mktemp("spill")))


@pytest.fixture(scope="session", autouse=True)
def _kernels_loaded():
    """The compiled kernels loaded (or compiled) once, as a worker does before it says ready:
    a test that drives a loop itself (a CAN rig against its simulated drive) would otherwise
    spend its first tick loading them, and the drive's heartbeat consumer would time out."""
    from exotrial.device.fast_trial import warm

    warm()


def assert_completed_or_safely_stopped(data, info, n: int) -> bool:
    """What a real-time trial must do on any machine, however loaded: complete with all its
    ``n`` samples, or stop on the deadline trip (the loop was late too often: the safety
    doing its job) with the drive commanded to zero torque in its last sample and every
    sample up to the trip recorded; never another fault, never a lost sample. Returns whether
    it completed (timing itself is bench/'s and the quiet-core suite's, ``-m timing``)."""
    from exotrial.channels import CH
    from exotrial.trips import DEADLINE

    assert info.missed_samples == 0, info
    if info.done:
        assert len(data) == n, (len(data), n)
        return True
    assert info.fault_code == DEADLINE, info.fault or info.stop_reason
    assert len(data) == info.n and 0 < len(data) <= n, (len(data), info.n)
    assert data[-1, CH["tau_cmd"]] == 0.0, data[-1]
    return False


# ---- the hazard register's verification (exotrial/safety/verification.py) -------------------
_HAZARD_TESTS: dict[str, dict] = {}  # node id -> {"hazards": [...], "outcome": ...}


def _hazards_of(item) -> list[str]:
    return [h for m in item.iter_markers("hazard") for h in m.args]


@pytest.hookimpl(tryfirst=True)
def pytest_collection_modifyitems(config, items):
    """Every test that claims a hazard, before -m deselects any: a claimed test that does
    not run and pass is a hazard not verified."""
    for item in items:
        hazards = _hazards_of(item)
        if hazards:
            _HAZARD_TESTS[item.nodeid] = {"hazards": hazards, "outcome": "not run"}


def pytest_runtest_setup(item):
    """A test naming a hazard the register does not have fails (a typo verifies nothing)."""
    hazards = _hazards_of(item)
    if hazards:
        from exotrial.safety.register import load

        unknown = sorted(set(hazards) - load().ids())
        if unknown:
            pytest.fail(f"unknown hazard id(s) {unknown}: exotrial/safety/hazards.yaml has "
                        f"{sorted(load().ids())}", pytrace=False)


def pytest_runtest_logreport(report):
    entry = _HAZARD_TESTS.get(report.nodeid)
    if entry is None:
        return
    # the call's outcome; a setup or teardown that did not pass counts too
    if (report.when == "call" or report.outcome != "passed") and entry["outcome"] in (
            "not run", "passed"):
        entry["outcome"] = report.outcome


def pytest_sessionfinish(session, exitstatus):
    """With EXOTRIAL_HAZARD_RESULTS set (.ci/run sets it): each claimed test's outcome, with
    the commit of the code under test, for `python -m exotrial.safety.verification`."""
    path = os.environ.get("EXOTRIAL_HAZARD_RESULTS")
    if not path or not _HAZARD_TESTS:
        return
    import json

    from exotrial.safety.verification import results_record

    Path(path).write_text(json.dumps(results_record(_HAZARD_TESTS), indent=1))
