"""The planner's in-process device (device/in_process.py): every fault path the worker owns
on its side holds here too: an operator STOP mid-trial (torque to zero on the next tick,
latched, the next trial refused until Reset), an Abort, a safety trip that latches, and the
configurations it must refuse (a real rig, real time, injected faults, a paced dry run)."""

from __future__ import annotations

from dataclasses import replace

import pytest

from exotrial.channels import CH
from exotrial.device.client import TrialRefused
from exotrial.device.in_process import InProcessRefused, in_process_device
from exotrial.device.messages import Command, Event
from exotrial.device.trial import TrialSpec
from exotrial.protocol import resolve
from exotrial.session.setup import memory_session
from exotrial.trips import OPERATOR, VELOCITY

SPRINT = TrialSpec(10.0, True, True, ((0.0, -0.12),), 2.4, 1.0)


@pytest.fixture
def runner():
    proto = resolve("protocols", "sprint-inertia-compensation").read_text()
    rig = resolve("rigs", "sim").read_text()
    r = memory_session(proto, rig, "sim7", seed=7)
    yield r
    r.close()


def _send_after_first_chunk(dev, cmd):
    sent = []

    def on_samples(_rows):
        if not sent:
            sent.append(cmd)
            dev.send(cmd)
    return on_samples


def test_an_operator_stop_mid_trial_zeroes_the_torque_latches_and_needs_a_reset(runner):
    dev = runner.open_device()
    data, info = dev.run_trial(SPRINT, _send_after_first_chunk(dev, Command.OPERATOR_STOP))
    assert not info.done and info.fault_code == OPERATOR
    assert len(data) < round(SPRINT.duration_s / 1e-3)  # it stopped at the next chunk
    assert data[-1, CH["tau_cmd"]] == 0.0  # the controlled end: zero commanded and recorded
    with pytest.raises(TrialRefused, match="latched"):
        dev.run_trial(SPRINT)
    dev.send(Command.RESET)
    assert dev.wait_for(Event.RESET_DONE, 1).fault == ""
    data, info = dev.run_trial(SPRINT)
    assert info.done and info.fault == ""


def test_an_abort_ends_the_trial_at_zero_torque_without_latching(runner):
    dev = runner.open_device()
    data, info = dev.run_trial(SPRINT, _send_after_first_chunk(dev, Command.ABORT))
    assert not info.done and info.stop_reason == "aborted by the operator"
    assert data[-1, CH["tau_cmd"]] == 0.0 and info.fault == ""
    assert dev.run_trial(SPRINT)[1].done  # nothing latched


def test_a_safety_trip_latches_until_reset(runner):
    cfg = runner.worker_config
    dev = in_process_device(replace(cfg, limits=replace(cfg.limits, velocity_limit=0.3)))
    data, info = dev.run_trial(SPRINT)
    assert info.fault_code == VELOCITY and not info.done
    assert data[-1, CH["tau_cmd"]] == 0.0
    with pytest.raises(TrialRefused, match="velocity"):
        dev.run_trial(SPRINT)


@pytest.mark.parametrize("change", [{"backend": "can_sim"}, {"clock": "realtime"},
                                    {"nobody": True}, {"pace": 1.0},
                                    {"inject": {"sensor_fault": "nan"}}])
def test_what_only_the_device_worker_may_run_is_refused(runner, change):
    cfg = replace(runner.worker_config)
    for k, v in change.items():
        setattr(cfg, k, v)
    with pytest.raises(InProcessRefused, match="in process"):
        in_process_device(cfg)
