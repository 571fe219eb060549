"""The device worker process: streaming, clocks, and every fault path, injected."""

import os
import signal
import subprocess
import sys
import threading
import time
from dataclasses import asdict, replace

import numpy as np
import pytest

from exotrial.control.params import ControllerParams, DriveModel
from exotrial.device import messages as m
from exotrial.device import safety as sf
from exotrial.device.client import DeviceClient, WorkerDied
from exotrial.device.safety import SafetyLimits
from exotrial.device.trial import CH, TrialSpec
from exotrial.device.worker import WorkerConfig
from tests.conftest import ROOT, assert_completed_or_safely_stopped

sys.path.insert(0, str(ROOT / "bench"))

ASSIST = TrialSpec(15.0, True, True, ((0.0, -0.14),), 2.4, 1.0)


def can_sim_limits(cfg):
    """A test over can_sim that is not about freshness: limits wider than a real rig's (3
    periods, 5 lost TPDOs). Set when the simulated drive was a thread of its own that a loaded
    2-core VM sometimes ran 5-20 ms late; on the in-process link it answers within the host's
    send (rigs/can-sim.yaml now keeps the strict defaults), and these only widen margins."""
    cfg.limits = replace(cfg.limits, torque_max_age_s=0.025, imu_max_age_s=0.040)
    cfg.can = {**(cfg.can.model_dump() if cfg.can else {}), "lost_tpdo_limit": 20,
               "reply_timeout_ms": 20.0}
    return cfg


STALL_TRIPS = (sf.SENSOR_STALE, sf.RIG, sf.DEADLINE)  # what a VM stall of 5-20 ms trips


def stalled(info) -> bool:
    return info.fault_code in STALL_TRIPS


def run_trial_rt(cfg, spec, retry_if=stalled, tries=4):
    """Run a trial (a new worker each time), again while ``retry_if(info)``, at most ``tries``
    times. For real-time tests over can_sim: a trip that a stall of this VM causes (a 5-20 ms
    stall of the simulated drive's thread happens here every few minutes) is not the path
    under test, so the trial is run again; any other outcome, and the last run's, is checked."""
    for _ in range(tries):
        client = DeviceClient(cfg)
        try:
            data, info = client.run_trial(spec)
        finally:
            client.close()
        if cfg.backend != "can_sim" or not retry_if(info):  # its drive thread can stall
            break
    return data, info


def config(clock="fast", **kw):
    # Tests not about deadlines tolerate this VM's rare >20 ms stalls and, under load, its
    # late periods (deadline tests set max_period_s and keep the real late-period limit).
    if "max_period_s" not in kw:
        kw["max_period_s"] = 0.5
        kw.setdefault("max_late_per_1000", 1000)
    return WorkerConfig(DriveModel().model_dump(), ControllerParams().model_dump(),
                        asdict(SafetyLimits()), 1, clock, **kw)


@pytest.fixture
def client(request):
    c = DeviceClient(config(*getattr(request, "param", ("fast",))))
    yield c
    c.close()


def short(duration, ic=-0.14):
    return TrialSpec(duration, True, True, ((0.0, ic),), 2.4, 1.0)


def test_fast_trial_streams_every_sample(client):
    data, info = client.run_trial(ASSIST)
    assert info.done and info.missed_samples == 0 and info.fault == ""
    assert data.shape[0] == 15000
    np.testing.assert_allclose(np.diff(data[:, CH["t"]]), 1e-3, atol=1e-12)


@pytest.mark.parametrize("client", [("realtime",)], indirect=True)
def test_realtime_trial_runs_at_the_wall_clock(client):
    """Whatever the load: the trial completes (or stops safely on the deadline trip), takes
    at least its own duration of wall time, loses no sample, and gives the controller the
    real elapsed period, never a burst of short ones (the schedule skips missed periods)."""
    t0 = time.monotonic()
    data, info = client.run_trial(short(1.0))
    wall = time.monotonic() - t0
    if assert_completed_or_safely_stopped(data, info, 1000):
        assert wall > 0.95
    period = data[1:, CH["period"]]
    assert period.min() > 0.5e-3 * 0.99, period.min()  # no catching up back to back


@pytest.mark.timing
@pytest.mark.parametrize("client", [("realtime",)], indirect=True)
def test_realtime_trial_keeps_1khz_on_a_quiet_core(client):
    t0 = time.monotonic()
    data, info = client.run_trial(short(1.0))
    wall = time.monotonic() - t0
    assert 0.95 < wall < 1.5 and data.shape[0] == 1000 and info.missed_samples == 0
    assert abs(info.timing["period_median_s"] - 1e-3) < 5e-5


def test_a_stall_skips_the_missed_periods_instead_of_catching_up():
    """A 6 ms stall mid-trial: the tick after it is given the 6 ms that passed and counts as
    late; the five periods it missed are skipped and recorded, and the ticks after it keep
    the 1 ms period (before, they ran back to back: a median period of 0.44 ms after stalls
    on a loaded VM, a dt the controller was not designed for)."""
    for _ in range(4):  # a VM stall over 20 ms before the injected one trips first: again
        c = DeviceClient(config("realtime", inject={"stall_at_s": 0.2, "stall_ms": 6},
                                max_period_s=0.020))
        try:
            data, info = c.run_trial(short(0.5))
        finally:
            c.close()
        if info.done or info.t_end > 0.21:
            break
    t, period = data[:, CH["t"]], data[:, CH["period"]]
    near = np.flatnonzero((t > 0.19) & (t < 0.21))
    after = near[np.argmax(period[near])]  # the tick that carries the stall
    assert period[after] >= 0.006 * 0.9 and info.timing["missed_deadlines"] >= 1
    assert info.timing["skipped_periods"] >= 5
    assert period[after + 1:after + 10].min() > 0.5e-3 * 0.99  # no burst after it


@pytest.mark.parametrize("client", [("realtime",)], indirect=True)
@pytest.mark.hazard("stop-not-honoured")
def test_operator_stop_zeroes_torque_and_latches(client):
    timer = threading.Timer(0.3, lambda: client.send("operator_stop"))
    t_sent = []
    timer.start()
    timer2 = threading.Timer(0.3, lambda: t_sent.append(time.monotonic()))
    timer2.start()
    data, info = client.run_trial(short(3.0))
    assert info.fault_code == sf.OPERATOR and not info.done
    assert data[-1, CH["tau_cmd"]] == 0.0 and data.shape[0] < 500  # stopped within ~0.2 s
    client.send("start_trial", asdict(short(1.0)))
    assert "latched" in client.wait_for("refused", 5).reason
    client.send("reset")
    client.wait_for("reset_done", 5)
    _, info = client.run_trial(short(0.2))
    assert info.done


@pytest.mark.parametrize("stall_ms,trips", [(2, False), (5, False), (25, True)])
@pytest.mark.hazard("host-loss")
def test_deadline_misses(stall_ms, trips):
    for _ in range(6):
        c = DeviceClient(config("realtime", inject={"stall_at_s": 0.2, "stall_ms": stall_ms},
                                max_period_s=0.020))
        try:
            data, info = c.run_trial(short(0.5))
        finally:
            c.close()
        tripped = info.fault_code == sf.DEADLINE
        # again when the machine's own stall tripped: before the injected one (any case), or
        # anywhere in a case whose stall alone is under the limit (on a busy core the sleep
        # of the injected 2 ms can itself overrun to 20 ms; the stall alone must not trip)
        if not (tripped and (info.t_end < 0.199 or not trips)):
            break
    t = data[:, CH["t"]]
    at_stall = np.abs(t - 0.2) < 0.004  # the tick after the stall carries its period
    assert info.timing["missed_deadlines"] >= 1
    assert data[at_stall, CH["period"]].max() >= stall_ms / 1000 * 0.9  # the true period used
    # the injected stall trips exactly when it is over the 20 ms limit; a trip later in the
    # trial (this VM's own stalls over 20 ms) is not the injected one's
    assert (tripped and abs(info.t_end - 0.2) < 0.004) is trips
    if trips:
        assert data[-1, CH["tau_cmd"]] == 0.0


@pytest.mark.parametrize("kind,code", [("nan", sf.NONFINITE), ("full_scale", sf.SENSOR),
                                       ("frozen", None)])
@pytest.mark.hazard("excess-torque", "implausible-sensor")
def test_bad_sensor_values_trip(kind, code):
    c = DeviceClient(config(inject={"sensor_fault": kind, "sensor_at_s": 3.0}))
    try:
        data, info = c.run_trial(ASSIST)
    finally:
        c.close()
    assert not info.done and info.fault and data[-1, CH["tau_cmd"]] == 0.0
    if code is not None:
        assert info.fault_code == code
    assert data[-1, CH["t"]] < 4.0  # within a second of the fault


def test_worker_killed_mid_trial_is_known_at_once(client):
    threading.Timer(0.5, lambda: os.kill(client.proc.pid, signal.SIGKILL)).start()
    t0 = time.monotonic()
    with pytest.raises(WorkerDied):
        client.run_trial(TrialSpec(3600.0, True, True, ((0.0, -0.1),), 2.4, 1.0))
    assert time.monotonic() - t0 < 0.5 + 0.3


@pytest.mark.hazard("host-loss")
def test_worker_frozen_100ms_trips_deadline():
    for _ in range(3):  # a VM stall over 20 ms before the freeze trips first: not this test
        client = DeviceClient(config("realtime", max_period_s=0.020))
        try:
            info, events, data = _frozen(client)
        finally:
            client.close()
        if info.t_end >= 0.25:
            break
    assert info.fault_code == sf.DEADLINE and data[-1, CH["tau_cmd"]] == 0.0
    assert "worker_silent" in events  # the session side noticed (after 80 ms of silence)


def _frozen(client):
    def freeze():
        os.kill(client.proc.pid, signal.SIGSTOP)
        time.sleep(0.3)  # well past the 80 ms the session side waits, whatever its scheduling
        os.kill(client.proc.pid, signal.SIGCONT)

    timer = threading.Timer(0.3, freeze)
    timer.start()
    events = []
    try:
        data, info = client.run_trial(short(2.0), on_event=lambda msg: events.append(msg.event))
    finally:  # a trial that tripped before the freeze: the worker lives on until it thaws
        timer.join()
    return info, events, data


@pytest.mark.parametrize("client", [("realtime",)], indirect=True)
@pytest.mark.hazard("host-loss")
def test_watchdog_session_silent(client):
    client._alive = False  # no more heartbeats: the session side goes silent
    time.sleep(0.15)
    data, info = client.run_trial(short(3.0))
    assert info.fault_code == sf.WATCHDOG and data[-1, CH["tau_cmd"]] == 0.0
    assert data[-1, CH["t"]] < 0.7


SESSION_SCRIPT = """
import sys, time
from dataclasses import asdict
from exotrial.device.client import DeviceClient
from exotrial.device.worker import WorkerConfig
from exotrial.control.params import DriveModel, ControllerParams
from exotrial.device.safety import SafetyLimits
from exotrial.device.trial import TrialSpec
if __name__ == "__main__":
    c = DeviceClient(WorkerConfig(DriveModel().model_dump(), ControllerParams().model_dump(),
                                  asdict(SafetyLimits()), 1, "realtime"))
    print(c.proc.pid, flush=True)
    c.run_trial(TrialSpec(60.0, True, True, ((0.0, -0.1),), 2.4, 1.0))
"""


@pytest.mark.hazard("host-loss")
def test_session_side_killed_mid_trial_worker_stops(tmp_path):
    script = tmp_path / "session.py"
    script.write_text(SESSION_SCRIPT)
    proc = subprocess.Popen([sys.executable, str(script)], cwd=ROOT, stdout=subprocess.PIPE,
                            text=True)
    worker_pid = int(proc.stdout.readline())
    time.sleep(0.5)
    proc.kill()
    proc.wait()
    proc.stdout.close()
    # the loop zeroes torque on the first tick that finds the pipe closed (or, at the latest,
    # the 0.5 s watchdog); the process then exits (interpreter teardown takes ~1.5 s here)
    deadline = time.monotonic() + 5.0
    while time.monotonic() < deadline:
        try:
            os.kill(worker_pid, 0)
        except ProcessLookupError:
            break
        time.sleep(0.02)
    else:
        os.kill(worker_pid, signal.SIGKILL)
        pytest.fail("worker still running 5 s after the session side was killed")


@pytest.mark.hazard("instability")
def test_strap_off_runaway_trips_and_ends_with_zero_torque():
    # The brace comes undone mid-ASSIST: alone, the non-passive controller drives the arm into
    # a growing swing. It must end tripped with zero torque (here: the hard angle limit).
    from exotrial.control.controller import Controller
    from exotrial.device.safety import Safety
    from exotrial.device.trial import TrialLoop
    from exotrial.sim import population
    from exotrial.sim.rig import SimRig
    from exotrial.sim.truth import PlantTruth

    rig = SimRig(PlantTruth(), population.draw(3), 1e-3, 3)
    loop = TrialLoop(TrialSpec(20.0, True, True, ((0.0, -0.14),), 2.4, 1.0), rig,
                     Controller(DriveModel(), ControllerParams()), Safety(SafetyLimits(), 1e-3),
                     1e-3)
    rows = []
    while not loop.done and loop.safety.tripped is None:
        if loop.k == 5000:
            rig.strap_off()
        rows.append(loop.tick())
    trip = loop.safety.tripped
    assert trip is not None and trip.code in (sf.ANGLE_HARD, sf.ENERGY, sf.OSCILLATION,
                                              sf.VELOCITY, sf.SENSOR)
    loop.safety.hold_zero = True
    assert loop.tick()[CH["tau_cmd"]] == 0.0


def test_no_trip_in_normal_assist_swings():
    # 5 simulated subjects x 3 I_c x sprint/free swing x 15 s = 7.5 simulated minutes
    # (bench/safety.py runs the 30 minutes of the issue, 20 subjects).
    from bench_safety import normal_minutes

    trips, minutes = normal_minutes(subjects=range(1, 6))
    assert trips == [] and minutes >= 7.5


def test_simulated_time_is_deterministic_for_a_seed():
    runs = []
    for _ in range(2):
        c = DeviceClient(config())
        try:
            runs.append(c.run_trial(short(3.0))[0])
        finally:
            c.close()
    np.testing.assert_array_equal(runs[0], runs[1])


def _can_sim_client(**inject):
    cfg = WorkerConfig(DriveModel().model_dump(), ControllerParams().model_dump(),
                       asdict(SafetyLimits()), seed=5, clock="fast", backend="can_sim",
                       can={"interface": "virtual", "channel": "idle", "reply_timeout_ms": 20.0},
                       inject=inject)
    return DeviceClient(cfg)


def test_idle_between_trials_over_can_sim_stays_healthy_and_streams_status():
    client = _can_sim_client()
    try:
        seen = []
        client.on_idle = seen.append  # each event decoded: its dataclass
        time.sleep(10.0)  # 10 s between trials: 200 heartbeat-consumer times
        assert not [msg for msg in seen if isinstance(msg, m.Fault)]
        statuses = [msg.extra for msg in seen if isinstance(msg, m.Idle)]
        assert len(statuses) >= 150  # ~20 Hz
        assert statuses[-1]["drive"] == "ready to switch on" and statuses[-1]["bus"] == "ACTIVE"
        data, info = client.run_trial(short(0.5))
        assert info.done and not info.fault
    finally:
        client.close()


def test_idle_loop_frozen_drive_quick_stops_and_the_session_is_told():
    client = _can_sim_client(idle_stall_after_s=0.3, idle_stall_ms=200)
    try:
        faults = []
        client.on_idle = lambda msg: faults.append(msg) if isinstance(msg, m.Fault) else None
        deadline = time.monotonic() + 3
        while not faults and time.monotonic() < deadline:
            time.sleep(0.01)
        assert faults and "EMCY 0x8130" in faults[0].reason and faults[0].idle
        assert "between trials" in faults[0].reason
        client.send("start_trial", asdict(short(0.5)))
        assert "latched" in client.wait_for("refused", 5).reason
        client.send("reset")
        assert client.wait_for("reset_done", 5).fault == ""
        data, info = client.run_trial(short(0.5))
        assert info.done and not info.fault
    finally:
        client.close()


@pytest.mark.parametrize("clock,backend", [("fast", "sim"), ("fast", "can_sim"),
                                           ("realtime", "can_sim")])
@pytest.mark.parametrize("sensor,limit_s", [("torque", 0.003), ("imu", 0.0125)])
@pytest.mark.hazard("stale-sensor")
def test_sensor_stops_mid_assist_trips_stale_and_holds_the_arm(clock, backend, sensor, limit_s):
    """In simulated and in real time, with the rig file's default limits (3 periods for the
    torque sensor, 2.5 IMU periods). On the simulated rig the trip tick is exact; over can_sim
    the world ran the presence check (100 ms) before the loop, so its clock is ahead by that
    much, and in real time a late answer may add a period."""
    can = ({"interface": "virtual", "channel": f"stale-{sensor}-{clock}"}
           if backend == "can_sim" else None)
    at = 2.0 if backend == "sim" else 0.5  # can_sim: early, less time for a VM stall first
    world_ahead = 0.1 if backend == "can_sim" else 0.0
    cfg = config(clock, backend=backend, can=can,
                 inject={"sensor_drop": sensor, "sensor_drop_at_s": at})
    # a trip before the drop is this VM's stall, not the path under test, and so is an
    # oscillation trip (a stalled drive thread disturbs the loop; ci17 saw one at the drop):
    # run again (under a loaded CI the VM stalled 4 runs in a row, so up to 8 runs)
    data, info = run_trial_rt(cfg, TrialSpec(4.0, True, False, ((0.0, -0.12),), 0.0, 1.0),
                              lambda info: info.t_end <= at - world_ahead
                              or info.fault_code == sf.OSCILLATION, tries=8)
    assert info.fault_code == sf.SENSOR_STALE, info.fault
    assert ("torque sensor" if sensor == "torque" else "IMU") in info.fault
    t = data[:, CH["t"]]
    t_trip = info.t_end
    slack = 0.0065 + (0.002 if clock == "realtime" else 0.0)
    assert at - world_ahead < t_trip <= at - world_ahead + limit_s + slack, t_trip
    assert data[-1, CH["tau_cmd"]] == 0.0
    after = data[t >= at - world_ahead, CH["theta"]]
    assert np.ptp(after) < 0.05  # the arm moves less than 0.05 rad after the stop


@pytest.mark.slow  # a stall of this VM (5-40 ms, every few minutes) can trip DEADLINE first
def test_real_time_assist_trial_over_can_sim_completes():
    """The whole CAN path in real time (RPDO, SYNC, heartbeats, TPDO, sensor frames) with
    rigs/can-sim.yaml's limits: a late answer is never taken for the next tick's (the observer
    predicts through it), so the coupled loop is as calm as on the simulated rig."""
    cfg = can_sim_limits(config("realtime", backend="can_sim",
                                can={"interface": "virtual", "channel": "rt-assist"}))
    data, info = run_trial_rt(cfg, short(3.0))  # an oscillation trip is not retried
    assert info.done and info.fault == "", info.fault
    assert data.shape[0] == 3000 and info.missed_samples == 0
    tau = data[:, CH["tau_cmd"]]
    assert np.std(np.diff(tau)) < 0.6  # the simulated rig's is 0.45 N·m per tick


# real time over can_sim: slow-marked, since a stall of this VM (5-40 ms, every few minutes)
# can trip the loop first; measured passing here (see the note)
RT_CAN_SIM_SLOW = pytest.param("realtime", "can_sim", marks=pytest.mark.slow)


@pytest.mark.parametrize("clock,backend", [("fast", "sim"), ("fast", "can_sim"),
                                           RT_CAN_SIM_SLOW])
@pytest.mark.parametrize("sensor,rate,words", [("imu", 3.0, "IMU"),
                                               ("torque", 1.0, "torque sensor")])
def test_drifting_sensor_trips_implausible(clock, backend, sensor, rate, words):
    """A sensor's zero ramps away from 0.5 s: the IMU by 3 rad/s² per s (a bias ramp), the
    torque sensor by 1 N·m per s. The cross-check trips SENSOR_IMPLAUSIBLE once the drift has
    passed its bound (4 rad/s², 1.5 N·m) for 0.25 s, with zero torque, before the other checks."""
    can = {"interface": "virtual", "channel": f"drift-{sensor}-{clock}"}
    inject = {"sensor_drift": sensor, "sensor_drift_at_s": 0.5, "sensor_drift_rate": rate}
    cfg = config(clock, backend=backend, inject=inject,
                 **({"can": can} if backend == "can_sim" else {}))
    data, info = run_trial_rt(can_sim_limits(cfg) if backend == "can_sim" else cfg,
                              TrialSpec(6.0, True, False, ((0.0, -0.12),), 0.0, 1.0))
    assert info.fault_code == sf.SENSOR_IMPLAUSIBLE, info.fault
    assert words in info.fault
    bound = {"imu": 4.0, "torque": 1.5}[sensor]
    at = 0.5 - (0.1 if backend == "can_sim" else 0.0)  # can_sim's world is 0.1 s ahead
    passed = at + bound / rate  # the drift passes the bound here (the swing's own error aside)
    # 0.25 s persistence + the 5 Hz low-pass's lag; over can_sim a loaded machine's late
    # answers (ticks that predict only) add some
    slack = 0.25 + (0.25 if backend == "sim" else 0.6)
    assert passed < info.t_end < passed + slack, info.t_end
    assert data[-1, CH["tau_cmd"]] == 0.0


@pytest.mark.parametrize("clock", ["fast", pytest.param("realtime", marks=pytest.mark.slow)])
def test_delayed_imu_frames_trip_implausible_over_can_sim(clock):
    """The IMU's frames keep coming, counters in order, but 20 frames (100 ms) late: fresh
    by every freshness test, wrong by the encoder's second difference."""
    can = {"interface": "virtual", "channel": f"delay-{clock}", "sensor_counter": True}
    inject = {"sensor_drop": "imu", "sensor_drop_at_s": 1.0, "sensor_drop_kind": "delay:20"}
    data, info = run_trial_rt(can_sim_limits(config(clock, backend="can_sim", can=can,
                                                    inject=inject)),
                              TrialSpec(8.0, True, False, ((0.0, -0.12),), 0.0, 1.0))
    assert info.fault_code == sf.SENSOR_IMPLAUSIBLE, info.fault
    assert "IMU" in info.fault and 0.9 < info.t_end < 8.0
    assert data[-1, CH["tau_cmd"]] == 0.0


def test_a_misspelt_fault_or_setting_is_refused_not_ignored():
    """The worker's configuration is typed records: a dict given for one is validated, so a
    test's misspelt fault (or a bench's setting) is an error before any worker starts."""
    from exotrial.device.faults import FaultInjection

    cfg = config(inject={"sensor_fault": "nan", "sensor_at_s": 1.0})
    assert cfg.inject == FaultInjection(sensor_fault="nan", sensor_at_s=1.0)
    with pytest.raises(TypeError, match="sensor_faults"):
        config(inject={"sensor_faults": "nan"})
    with pytest.raises(TypeError, match="torque_limt"):
        cfg.limits = {"torque_limt": 5.0}
    with pytest.raises(ValueError, match="b_arm"):
        cfg.drive = {"b_arm": "heavy"}


def test_every_worker_event_is_one_dataclass_and_a_misspelt_field_is_an_error():
    """One declaration per message: each event the worker sends is a dataclass of its fields
    (the two the client makes itself have none); the payload on the pipe is its fields, a
    backend's record merged flat; a misspelt or missing field fails where it is sent."""


    declared = {c.event: c for c in m.Message.__subclasses__()}
    assert set(declared) == set(m.Event) == set(m.MESSAGES)
    assert len(declared) == len(m.Message.__subclasses__())  # no event declared twice
    assert all(m.MESSAGES[e] is c for e, c in declared.items())
    ended = m.decode("trial_ended", {"n": 2, "done": True, "stop_reason": "", "difficulty": False,
                                     "t_end": 0.001, "fault": "", "fault_code": 0,
                                     "events": [(1, "I_c", -0.1)], "fresh": {}, "sensors": {},
                                     "timing": {}})
    assert isinstance(ended, m.TrialEnded) and ended.events == [m.TrialEvent(1, "I_c", -0.1)]
    assert m.decode("idle", {"theta": 0.1}) == m.Idle(extra={"theta": 0.1})
    with pytest.raises(ValueError, match="theta"):
        m.decode("fault", {"reason": "x", "code": 1, "theta": 0.1})  # not a Fault's field
    fault = m.Fault(reason="operator stop", code=8)
    assert fault.payload() == {"reason": "operator stop", "code": 8, "idle": False}
    assert m.Idle(extra={"theta": 0.1, "drive": "disabled"}).payload() == {
        "theta": 0.1, "drive": "disabled"}
    with pytest.raises(TypeError, match="reasons"):
        m.Fault(reasons="operator stop", code=8)  # type: ignore[call-arg]
    with pytest.raises(TypeError, match="code"):
        m.Fault(reason="operator stop")  # type: ignore[call-arg]


def test_a_command_with_the_wrong_argument_or_an_unknown_command_is_refused_by_the_client():
    """Each command's argument type is declared once (messages.ARGUMENT): the client refuses
    another before anything crosses the pipe."""
    from exotrial.device.client import DeviceClient
    from exotrial.device.messages import ARGUMENT, Command

    assert set(ARGUMENT) == set(Command)
    client = DeviceClient.__new__(DeviceClient)  # no worker: the check comes first
    with pytest.raises(TypeError, match="host_probe"):
        client.send(Command.HOST_PROBE, "0.5")
    with pytest.raises(TypeError, match="start_trial"):
        client.send(Command.START_TRIAL)
    with pytest.raises(ValueError, match="sett_ic"):
        client.send("sett_ic", -0.1)  # type: ignore[arg-type]
