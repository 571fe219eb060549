"""One contract, every rig backend (python-can's back-to-back habit): the same assertions run
against the simulated rig and the CAN rig on a simulated CiA 402 drive."""

import math

import pytest

from exotrial.control.params import ControllerParams
from exotrial.device.backend import RigBackend, open_backend
from exotrial.sim.subject import SubjectParams
from exotrial.sim.truth import PlantTruth

CAN_SIM = {"interface": "virtual", "channel": "contract", "reply_timeout_ms": 20.0}


@pytest.fixture(params=["sim", "can_sim"])
def backend(request):
    """(rig, the simulated world behind it)."""
    can = CAN_SIM if request.param == "can_sim" else None
    rig, drive = open_backend(request.param, PlantTruth(), SubjectParams.draw(4),
                              ControllerParams(), 4, can)
    world = rig if request.param == "sim" else rig.simulation
    yield rig, world
    rig.disable()
    if drive is not None:
        rig.close()
        drive.shutdown()


def test_states_the_interface(backend):
    rig, _ = backend
    assert isinstance(rig, RigBackend)
    assert rig.name in ("sim", "can") and rig.dt == 1e-3 and rig.fault is None


def test_one_advance_is_one_period_of_the_world(backend):
    rig, world = backend
    rig.start_trial(coupled=True, sprint=False)
    k0 = world._k
    for _ in range(50):
        rig.write(0.0)
        rig.advance()
    assert world._k - k0 == 50 and rig.fault is None


def test_coupled_torque_moves_the_arm_its_way_and_sensors_are_finite(backend):
    rig, world = backend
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
    rig, world = backend
    rig.start_trial(coupled=True, sprint=False)
    rig.write(5.0)
    rig.advance()
    rig.disable()
    for _ in range(20):
        rig.write(5.0)
        rig.advance()
        assert world.tau_cmd == 0.0


def test_uncoupled_keeps_the_drive_off_and_reads_the_leg(backend):
    rig, world = backend
    rig.start_trial(coupled=False, sprint=False)
    for _ in range(300):
        rig.write(5.0)
        rig.advance()
        assert world.tau_cmd == 0.0
    theta, tau_s, _acc, gyro = rig.read()
    assert tau_s == 0.0 and math.isfinite(theta) and math.isfinite(gyro)
    assert isinstance(rig.difficulty, bool)
