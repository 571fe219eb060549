"""One contract, every rig backend (python-can's back-to-back habit): the same assertions run
against the simulated rig and the CAN rig on a simulated CiA 402 drive."""

import math

import pytest

from exotrial.bus.can_settings import CanSettings
from exotrial.control.params import ControllerParams
from exotrial.device.backend import RigBackend, open_backend
from exotrial.sim import population
from exotrial.sim.truth import PlantTruth

CAN_SIM = CanSettings(interface="virtual", channel="contract", reply_timeout_ms=20.0)


@pytest.fixture(params=["sim", "can_sim"])
def backend(request):
    """(rig, the simulated world behind it, can_sim's simulated drive or None)."""
    can = CAN_SIM if request.param == "can_sim" else None
    opened = open_backend(request.param, PlantTruth(), population.draw(4),
                          ControllerParams(), 4, can)
    rig, world, drive = opened.rig, opened.world, opened.drive
    assert world is (rig if request.param == "sim" else drive.rig)
    yield rig, world, drive
    rig.disable()
    if drive is not None:
        rig.close()
        drive.shutdown()


def test_states_the_interface(backend):
    rig, _, _ = backend
    assert isinstance(rig, RigBackend)
    assert rig.name in ("sim", "can") and rig.dt == 1e-3 and rig.fault is None


def test_one_advance_is_one_period_of_the_world(backend):
    rig, world, _ = backend
    rig.start_trial(coupled=True, sprint=False)
    k0 = world.k
    for _ in range(50):
        rig.write(0.0)
        rig.advance()
    assert world.k - k0 == 50 and rig.fault is None


def test_coupled_torque_moves_the_arm_its_way_and_sensors_are_finite(backend):
    rig, world, _ = backend
    rig.start_trial(coupled=True, sprint=False)
    assert world.enabled
    th0 = rig.read()[0]
    for _ in range(150):
        reading = rig.read()
        assert len(reading) == 4 and all(math.isfinite(v) for v in reading)
        rig.write(5.0)
        rig.advance()
    assert rig.read()[0] - th0 > 0.02  # the encoder follows the commanded torque's sign
    assert rig.fault is None


def test_disable_means_zero_torque_whatever_is_written(backend):
    rig, world, _ = backend
    rig.start_trial(coupled=True, sprint=False)
    rig.write(5.0)
    rig.advance()
    rig.disable()
    for _ in range(20):
        rig.write(5.0)
        rig.advance()
        assert world.tau_cmd == 0.0


def test_uncoupled_keeps_the_drive_off_and_reads_the_leg(backend):
    rig, world, _ = backend
    rig.start_trial(coupled=False, sprint=False)
    for _ in range(300):
        rig.write(5.0)
        rig.advance()
        assert world.tau_cmd == 0.0
    theta, tau_s, _acc, gyro = rig.read()
    assert tau_s == 0.0 and math.isfinite(theta) and math.isfinite(gyro)
    assert isinstance(rig.difficulty, bool)


def _members() -> set[str]:
    """Every member RigBackend states: its annotations and its methods and properties."""
    own = {n for n in vars(RigBackend) if not n.startswith("_")}
    return own | set(RigBackend.__annotations__)


def test_every_stated_member_is_the_backends_own(backend):
    """No member the loop or the worker uses is left to a getattr default: each is on the
    backend's class (or set by its constructor), not reached through a fallback."""
    rig, _, _ = backend
    members = _members()
    assert {"keep_still", "drive_torque", "came_up", "host_loss", "sensor_summary",
            "reset_sensor_stats", "close", "bus_load", "error_history"} <= members
    missing = [n for n in members if not hasattr(type(rig), n) and n not in vars(rig)]
    assert not missing


def test_sensor_ages_say_how_old_each_reading_is(backend):
    rig, _, _ = backend
    rig.start_trial(coupled=True, sprint=False)
    for _ in range(30):
        rig.read()
        rig.write(0.0)
        rig.advance()
    rig.read()
    ages = rig.sensor_ages()
    assert len(ages) == 3 and all(0.0 <= a < 0.02 for a in ages)  # a few periods at most


def test_idle_reports_the_rig_with_the_drive_off(backend):
    rig, world, _ = backend
    rig.start_trial(coupled=True, sprint=False)
    rig.write(5.0)
    rig.advance()
    status = rig.idle()
    assert {"theta", "tau_s", "acc", "gyro", "drive", "bus"} <= set(status)
    assert all(math.isfinite(status[k]) for k in ("theta", "tau_s", "acc", "gyro"))
    assert world.tau_cmd == 0.0 and "enabled" not in status["drive"].replace("disabled", "")


def test_drive_torque_is_what_the_drive_applies(backend):
    rig, _, _ = backend
    rig.start_trial(coupled=True, sprint=False)
    for _ in range(20):
        rig.write(4.0)
        rig.advance()
    applied = rig.drive_torque(4.0)
    assert applied == pytest.approx(4.0, abs=0.05)  # can_sim: 0x6077 of the latest SYNC
    rig.disable()
    for _ in range(5):
        rig.write(4.0)
        rig.advance()
    assert rig.name == "sim" or rig.drive_torque(4.0) == pytest.approx(0.0, abs=0.05)


def test_keep_still_stops_the_simulated_subject(backend):
    rig, world, _ = backend
    rig.start_trial(coupled=True, sprint=True)
    rig.keep_still()
    for _ in range(200):
        rig.read()
        rig.write(0.0)
        rig.advance()
    assert world.still and world.tau_mus == 0.0


def test_came_up_names_every_part_and_the_bus_figures_are_typed(backend):
    rig, _, _ = backend
    came = rig.came_up()
    assert set(came) == {"drive_identity", "eds", "watchdog", "sensors", "sensor_nodes", "bus"}
    assert all(isinstance(v, dict) for v in came.values())
    assert isinstance(rig.bus_load, dict)
    assert rig.error_history is None or all(isinstance(c, int) for c in rig.error_history)
    if rig.name == "can":  # what the start-up read from the simulated drive
        assert came["drive_identity"] and came["bus"] and rig.bus_load["share"] > 0.0
        assert came["sensors"]
    else:
        assert not any(came.values()) and rig.bus_load == {}


def test_sensor_stats_count_one_trial(backend):
    rig, _, _ = backend
    rig.start_trial(coupled=True, sprint=False)
    for _ in range(100):
        rig.read()
        rig.write(0.0)
        rig.advance()
    first = rig.sensor_summary()
    rig.reset_sensor_stats()
    rig.advance()
    again = rig.sensor_summary()
    if rig.name == "sim":
        assert first == {} and again == {}
    else:
        frames = lambda s: sum(f["frames"] for f in s["feeds"].values())  # noqa: E731
        assert frames(first) >= 100 and frames(again) < frames(first)


def test_host_loss_is_measured_or_said_not_to_apply(backend):
    rig, _, _ = backend
    out = rig.host_loss()
    assert "ok" in out
    if rig.name == "sim":
        assert out["ok"] and "no drive of its own" in out["not_applicable"]


def test_a_fault_of_the_backends_own_lives_until_reset_once_its_cause_is_gone(backend):
    """The fault life cycle: set by the backend, tripped on by the loop (tests/test_worker.py),
    kept while its cause persists, cleared by reset_fault once it is gone. The simulated rig
    has none of its own: its fault stays None through a reset."""
    rig, _, drive = backend
    if drive is None:
        rig.reset_fault()
        assert rig.fault is None
        return
    drive.inject.add("fault_bit")
    rig.idle()
    assert "fault bit" in rig.fault
    rig.reset_fault(timeout=0.1)
    assert rig.fault  # the cause persists: still a fault
    drive.inject.discard("fault_bit")
    rig.reset_fault()
    assert rig.fault is None
    rig.idle()
    assert rig.fault is None


def test_close_releases_the_rig(backend):
    rig, world, _ = backend
    rig.start_trial(coupled=True, sprint=False)
    rig.write(3.0)
    rig.advance()
    rig.close()
    assert world.tau_cmd == 0.0 or not world.enabled


def test_a_wrapper_forwards_the_interface_and_nothing_else():
    """RigWrapper forwards every member RigBackend declares (a wrapper is a rig) and has no
    catch-all: a member nobody declared is not reached through it."""
    from exotrial.device.backend import RigWrapper
    from exotrial.sim.rig import SimRig

    declared = {n for n in dir(RigBackend) if not n.startswith("_")} | set(
        RigBackend.__annotations__)
    wrapped = RigWrapper(SimRig(PlantTruth(), population.draw(4), 1e-3, 4))
    assert all(hasattr(wrapped, n) for n in declared)
    assert "__getattr__" not in vars(RigWrapper)
    assert not hasattr(wrapped, "subject") and not hasattr(wrapped, "mech")
