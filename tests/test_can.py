"""The CAN rig against a simulated CiA 402 drive on a python-can virtual bus: start-up,
streaming and every fault path, each ending in the safe state with no torque latched."""

import gc
import itertools
import re
import struct
import time

import can
import numpy as np
import pytest

from exotrial.control.controller import Controller
from exotrial.control.params import ControllerParams, DriveModel
from exotrial.device import safety as sf
from exotrial.device.can_rig import CanRig, CanSettings, CanSetupError
from exotrial.device.safety import Safety, SafetyLimits
from exotrial.device.trial import CH, TrialLoop, TrialSpec
from exotrial.sim import population
from exotrial.sim.can_drive import SimulatedDrive
from exotrial.sim.can_link import link
from exotrial.sim.rig import SimRig
from exotrial.sim.sensor_outputs import SensorOutputs
from exotrial.sim.truth import PlantTruth

_channels = itertools.count()
SETTINGS = CanSettings(interface="virtual", channel="unused", reply_timeout_ms=20.0)


class Pair:
    """The CAN rig and a simulated drive: on python-can's virtual bus (the drive has its own
    receive thread), or on can_sim's in-process link (the drive answers in the host's send)."""

    def __init__(self, drive_cls=SimulatedDrive, settings=SETTINGS, on_link=False,
                 sensors=None, two_axis=False):
        ch = f"exotrial-test-{next(_channels)}"
        if on_link:
            self.bus_host, self.bus_drive = link(ch)
        else:
            self.bus_host = can.Bus(interface="virtual", channel=ch, receive_own_messages=False)
            self.bus_drive = can.Bus(interface="virtual", channel=ch, receive_own_messages=False)
        sim = SimRig(PlantTruth(), population.draw(1), 1e-3, 1)
        self.rig = CanRig(settings, 1e-3, bus=self.bus_host, sensors=sensors,
                          two_axis=two_axis)
        self.drive = drive_cls(self.bus_drive, sim, settings.node_id, settings.rated_torque_Nm,
                               settings.counts_per_rev, SensorOutputs(self.rig.plan))
        # designed before connect: once connected, the host must not go quiet for the drive's
        # 50 ms heartbeat consumer time before the trial starts (the worker's idle loop sees to
        # that; a test has only the time between its lines)
        self.ctl = Controller(DriveModel(), ControllerParams())

    def loop(self, seconds=1.0, ic=-0.1, limits=None):
        spec = TrialSpec(seconds, True, False, ((0.0, ic),), 0.0, 1.0)
        return TrialLoop(spec, self.rig, self.ctl, Safety(limits or SafetyLimits(), 1e-3), 1e-3)

    def close(self):
        self.drive.shutdown()
        self.rig.close()
        self.bus_drive.shutdown()


@pytest.fixture
def pair():
    # as the worker does (host_timing: gc frozen): a full collection of this long test
    # process (~0.1 s after hundreds of tests) inside the drive's 50 ms heartbeat consumer
    # time would read as a lost host
    gc.collect()
    gc.disable()
    p = Pair()
    p.rig.connect()
    try:
        yield p
    finally:
        p.close()
        gc.enable()


def test_startup_configures_and_reads_back(pair):
    od = pair.drive.od
    assert struct.unpack("<I", od[(0x1016, 1)])[0] == (100 << 16) | 50
    assert struct.unpack("<h", od[(0x6007, 0)])[0] == 3 and od[(0x6060, 0)] == b"\x0a"
    assert od[(0x1600, 0)] == b"\x02" and od[(0x1A00, 0)] == b"\x03"
    assert pair.drive.nmt == "OPERATIONAL" and pair.rig.fault is None


def test_streaming_trial_over_can(pair):
    loop = pair.loop(1.0)
    data = loop.run_fast()
    assert loop.safety.tripped is None and len(data) == 1000
    assert pair.drive.state == "operation enabled"
    assert np.ptp(data[:, CH["theta"]]) > 0.01  # the leg swings; the encoder follows
    pair.rig.disable()
    time.sleep(0.02)  # the drive handles the frame on its own thread
    # quick stop with 0x605A = 2 (the default): the ramp, then switch on disabled, motor off
    assert pair.drive.state == "switch on disabled" and pair.drive.target == 0.0


class NoConsumer(SimulatedDrive):
    """A drive that acknowledges the heartbeat consumer time but does not keep it."""

    def on_message_received(self, msg):
        d = bytes(msg.data)
        if (msg.arbitration_id == 0x600 + self.id and d[0] & 0xE0 == 0x20
                and struct.unpack_from("<H", d, 1)[0] == 0x1016):
            self.send(0x580 + self.id, bytes([0x60]) + d[1:4] + b"\0\0\0\0")  # acked, ignored
            return
        super().on_message_received(msg)


def test_refuses_to_enable_without_heartbeat_consumer():
    p = Pair(NoConsumer)
    try:
        with pytest.raises(CanSetupError, match=r"Consumer heartbeat time \(0x1016:01\) read "
                           r"back as 0x0, written 0x640032; refusing to enable"):
            p.rig.connect()
        assert p.drive.state == "switch on disabled"
    finally:
        p.close()


def run_with_fault(pair, inject, at_tick=300):
    """Ticks paced to the wall clock, as the worker runs them: a fault judged by time (the
    drive's heartbeat, three producer times) must be given that time, whatever the speed of
    the machine (unpaced, a fast one ran the 1700 ticks after the injection in under 300 ms)."""
    loop = pair.loop(2.0)
    rows = []
    start = time.perf_counter()
    while not loop.done:
        if loop.k == at_tick:
            inject(pair)
        rows.append(loop.tick())
        if loop.safety.tripped:
            break
        rest = start + loop.k * loop.dt - time.perf_counter()
        if rest > 0:
            time.sleep(rest)
    pair.rig.disable()
    return loop, np.array(rows)


def _interface_down(timeout):
    raise OSError(100, "Network is down")


@pytest.mark.parametrize("name,inject,words", [
    ("heartbeat", lambda p: p.drive.inject.add("no_heartbeat"), "heartbeat lost"),
    ("emcy", lambda p: p.drive.inject.add("emcy"), "EMCY 0x2310"),
    ("fault bit", lambda p: p.drive.inject.add("fault_bit"), "fault bit"),
    ("lost frames", lambda p: p.drive.inject.add("drop_tpdo"), "no TPDO"),
    ("error frame", lambda p: p.bus_drive.send(can.Message(is_error_frame=True)), "error frame"),
    # the loop reads the bus itself: a receive that fails (the interface went down)
    ("receive", lambda p: setattr(p.bus_host, "_recv_internal", _interface_down),
     "CAN receive failed: .*Network is down"),
])
@pytest.mark.hazard("drive-fault")
def test_faults_end_safe(pair, name, inject, words):
    loop, data = run_with_fault(pair, inject)
    trip = loop.safety.tripped
    assert trip is not None and trip.code == sf.RIG and re.search(words, trip.detail), trip
    assert data[-1, CH["tau_cmd"]] == 0.0 and pair.rig.tau == 0.0
    deadline = time.monotonic() + 0.2  # the drive takes the quick stop on its own thread
    while time.monotonic() < deadline and pair.drive.state not in ("quick stop active", "fault"):
        time.sleep(0.005)
    assert pair.drive.target == 0.0 or pair.drive.state in ("quick stop active", "fault")


def test_transmit_queue_full(pair, monkeypatch):
    def full(*a, **k):
        raise can.CanOperationError("Transmit buffer full")

    loop, data = run_with_fault(pair, lambda p: monkeypatch.setattr(p.bus_host, "send", full))
    assert "transmit failed" in loop.safety.tripped.detail
    assert data[-1, CH["tau_cmd"]] == 0.0


@pytest.mark.hazard("host-loss")
def test_host_loop_frozen_drive_stops_by_itself(pair):
    loop = pair.loop(1.0)
    for _ in range(200):
        loop.tick()
    assert pair.drive.state == "operation enabled"
    time.sleep(0.12)  # the loop freezes: no RPDO, no SYNC, no host heartbeat
    # 0x6007 = 3 (quick stop) and 0x605A = 2 (then switch on disabled): the motor unpowered
    assert pair.drive.state == "switch on disabled" and pair.drive.target == 0.0
    assert pair.drive.od[(0x1003, 1)] == struct.pack("<I", 0x8130)  # logged
    for _ in range(5):  # the host back, still asking for torque: the drive stays off
        pair.rig.advance()
    assert pair.drive.state == "switch on disabled" and "EMCY 0x8130" in pair.rig.fault


@pytest.mark.parametrize("option,state", [(1, "fault"), (2, "switch on disabled")])
def test_heartbeat_loss_reaction_follows_0x6007(option, state):
    p = Pair(settings=SETTINGS.model_copy(update={"abort_connection_option": option}))
    try:
        p.rig.connect()
        loop = p.loop(1.0)
        for _ in range(100):
            loop.tick()
        time.sleep(0.12)
        assert p.drive.state == state and p.drive.target == 0.0
    finally:
        p.close()


@pytest.mark.hazard("bus-loss")
def test_bus_off(pair, monkeypatch):
    loop, data = run_with_fault(pair, lambda p: monkeypatch.setattr(
        type(p.bus_host), "state", property(lambda self: can.BusState.ERROR), raising=False))
    assert "bus-off" in loop.safety.tripped.detail and data[-1, CH["tau_cmd"]] == 0.0


def test_uncoupled_keeps_the_drive_disabled(pair):
    """UNCOUPLED: the drive is never enabled and never given torque. Whatever the load: a
    host stalled past the drive's heartbeat consumer (50 ms) leaves it switched on disabled
    by its own host-loss reaction, and the loop knows (the rig's heartbeat fault); neither
    state enables the drive."""
    spec = TrialSpec(0.5, False, True, ((0.0, 0.0),), 2.0, 1.0)
    loop = TrialLoop(spec, pair.rig, Controller(DriveModel(), ControllerParams()),
                     Safety(SafetyLimits(), 1e-3), 1e-3)
    data = loop.run_fast()
    assert np.all(data[:, CH["tau_cmd"]] == 0.0) and pair.drive.target == 0.0
    # "switch on disabled": the host stalled and the drive stopped itself (its EMCY may
    # still be on its way); "ready to switch on": no stall
    assert pair.drive.state in ("ready to switch on", "switch on disabled"), pair.drive.state


def test_idle_keeps_the_drive_alive_and_reports_its_state(pair):
    t_end = time.monotonic() + 1.0  # 20 heartbeat-consumer times with no trial running
    while time.monotonic() < t_end:
        status = pair.rig.idle()
        time.sleep(0.001)
    assert pair.rig.fault is None and pair.drive.state != "fault"
    assert status["drive"] == "ready to switch on" and status["heartbeat_age_ms"] < 300
    assert pair.drive.target == 0.0


def test_host_silent_drive_stops_by_itself_then_fault_reset(pair):
    for _ in range(50):
        pair.rig.idle()
    time.sleep(0.12)  # the host loop freezes: no heartbeat for 120 ms (consumer time 50 ms)
    assert pair.drive.state == "switch on disabled" and pair.drive.target == 0.0
    for _ in range(5):
        pair.rig.idle()
    assert "EMCY 0x8130" in pair.rig.fault
    pair.rig.reset_fault()
    assert pair.rig.fault is None and pair.drive.state != "fault"
    for _ in range(20):
        pair.rig.idle()
    assert pair.rig.fault is None


@pytest.mark.hazard("drive-fault")
def test_fault_reset_refused_while_the_cause_persists(pair):
    pair.drive.inject.add("fault_bit")
    pair.rig.idle()
    assert "fault bit" in pair.rig.fault
    pair.rig.reset_fault(timeout=0.1)
    assert "still in fault after a fault reset" in pair.rig.fault


def _drop(pair, sensor, kind, at_s=0.3, seconds=0.6):
    # early: over can_sim the coupled loop can trip the oscillation detector after ~0.7 s (the
    # known can_sim problem, see tests/test_rigfile.py)
    pair.drive.sensor_faults[sensor] = (kind, at_s)
    loop = pair.loop(seconds)
    rows = []
    while not loop.done:
        rows.append(loop.tick())
        if loop.safety.tripped:
            break
    pair.rig.disable()
    return loop, np.array(rows)


@pytest.mark.parametrize("sensor,limit_s", [("torque", 0.003), ("imu", 0.0125)])
@pytest.mark.hazard("stale-sensor")
def test_sensor_frames_stop_mid_trial_trip_stale(pair, sensor, limit_s):
    extra = []  # pairs of the runs again (the fixture closes its own)
    for _ in range(3):  # a stall of this VM's drive thread over 20 ms before the drop trips
        loop, data = _drop(pair, sensor, "stop")  # first: that is not this test, run again
        trip = loop.safety.tripped
        offset = pair.drive.rig.k * 1e-3 - loop.k * 1e-3
        if trip is None or trip.t + offset > 0.3:
            break
        pair = Pair()
        extra.append(pair)
        pair.rig.connect()
    for p in extra:
        p.close()
    assert trip is not None and trip.code == sf.SENSOR_STALE, trip
    name = "torque sensor" if sensor == "torque" else "IMU"
    assert trip.detail.startswith(f"{name}: no new value")
    # within the limit plus one period (and the IMU's own period) of the last frame, on the
    # simulated world's clock (it started before the loop: the presence check before enabling)
    assert 0.3 < trip.t + offset <= 0.3 + limit_s + 0.0065, (trip.t, offset)
    assert data[-1, CH["tau_cmd"]] == 0.0 and pair.rig.tau == 0.0


def test_no_sensor_frames_the_coupled_trial_refuses_naming_them(pair):
    pair.drive.sensor_faults = {"torque": ("stop", 0.0), "imu": ("stop", 0.0)}
    loop = pair.loop(1.0)
    loop.tick()
    trip = loop.safety.tripped
    assert trip is not None and trip.code == sf.RIG and loop.k == 1
    assert "sensors missing before enabling: torque (TORQUE.Torque (frame 0x300" in trip.detail
    assert "imu (IMU.YawRate (frame 0x310" in trip.detail and "0 of ~20 samples" in trip.detail
    assert pair.drive.state != "operation enabled" and pair.drive.target == 0.0


@pytest.mark.hazard("stale-sensor")
def test_frozen_frames_with_a_stuck_counter_are_stale():
    settings = SETTINGS.model_copy(update={"sensor_counter": True})
    p = Pair(settings=settings)
    p.rig.connect()
    try:
        loop, data = _drop(p, "torque", "freeze")
        assert loop.safety.tripped.code == sf.SENSOR_STALE, loop.safety.tripped
        assert loop.safety.tripped.detail.startswith("torque sensor")
    finally:
        p.close()


@pytest.mark.parametrize("on_link", [False, True], ids=["virtual bus", "in-process link"])
def test_a_late_answer_never_passes_for_the_next_ticks(on_link):
    """The drive answers one SYNC 5 ms late: that tick has no new position (the observer
    predicts), and the late answer, arriving during the next tick, is not taken for that
    tick's: whenever the rig says its position is fresh, it is what the world shows."""
    pair = Pair(on_link=on_link)
    pair.rig.connect()
    try:
        _late_answer(pair)
    finally:
        pair.close()


@pytest.mark.timing
@pytest.mark.parametrize("on_link", [False, True], ids=["virtual bus", "in-process link"])
def test_on_a_quiet_core_the_late_answer_is_seen_late(on_link):
    """Timing (quiet core): the tick whose answer was held back 5 ms finds no fresh
    position. Under load the host's own tick can be later than the answer, so the property
    test above does not ask it."""
    pair = Pair(on_link=on_link)
    pair.rig.connect()
    try:
        assert 300 in _late_answer(pair)
    finally:
        pair.close()


def _late_answer(pair) -> list[int]:
    """One 1 s trial whose SYNC at tick 300 is answered 5 ms late: the ticks that had no
    fresh position; asserts that every fresh one is the world's."""
    pair.rig.reply_timeout_s = 0.002
    # the late answer holds the torque frame back too: not a freshness test, 10 periods
    loop = pair.loop(1.0, limits=SafetyLimits(torque_max_age_s=0.010))
    world = pair.drive.rig
    late, mismatch = [], 0
    while not loop.done:
        if loop.k == 300:
            pair.drive.inject.add("late_tpdo")
        k = loop.k
        loop.tick()
        if pair.rig.sensor_ages()[2] > 0:
            late.append(k)
            continue
        theta_world = round(world.mech.th / world.q) * world.q
        mismatch += abs(pair.rig.theta - theta_world) > 1e-9
    assert loop.safety.tripped is None
    assert "late_tpdo" not in pair.drive.inject  # the late answer was sent
    # whatever the load (a busy machine had 55 late ticks in 1000, and a host tick later
    # than the answer sees it in time): a fresh position is always the world's
    assert mismatch == 0
    return late


def test_observer_predicts_through_a_missing_angle():
    """A tick without a new angle: predicting only keeps the command smooth; the old angle
    fed again (the arm seemingly stopped) makes the LQ loop answer with a torque spike."""
    def run(missing):
        sim = SimRig(PlantTruth(), population.draw(2), 1e-3, 2)
        ctl = Controller(DriveModel(), ControllerParams())
        taus, last = [], 0.0
        for k in range(1500):
            th, tau_s, acc, _ = sim.read()
            th_in = (None if missing == "none" else last) if k % 100 == 50 else th
            last = th
            tau = ctl.step(th_in, tau_s, acc)
            taus.append(tau)
            sim.write(tau)
            sim.advance()
        jumps = np.abs(np.diff(taus))  # jumps[k]: from tick k to k+1
        at = [k + d for k in range(50, 1500, 100) for d in (-1, 0)]  # into and out of it
        return jumps[at].max()

    smooth, spiked = run("none"), run("repeat")
    assert spiked > 3.0 > smooth, (smooth, spiked)


def _refused(setup, words):
    p = Pair()
    try:
        setup(p)
        with pytest.raises(CanSetupError, match=words):
            p.rig.connect()
        assert p.drive.state != "operation enabled" and p.rig.enabled is False
    finally:
        p.close()


def test_startup_refuses_a_drive_without_cst():
    def no_cst(p):
        p.drive.od[(0x6502, 0)] = struct.pack("<I", 1 << 7)  # CSP only
    _refused(no_cst, r"0x6502 \(supported drive modes\) reads 0x00000080, without cyclic "
                     r"synchronous torque")


def test_startup_refuses_when_0x6061_never_follows():
    _refused(lambda p: p.drive.inject.add("mode_stuck"),
             r"0x6061 \(modes of operation display\) shows 0, not 10")


class AbortsMapping(SimulatedDrive):
    """A drive that refuses the TPDO mapping (e.g. the object is not mappable on it)."""

    def _refuse_write(self, index, sub):
        return "access" if (index, sub) == (0x1A00, 2) else super()._refuse_write(index, sub)


def connect_fails(p: Pair) -> str:
    """Connect must refuse; the message (the pair is closed either way)."""
    try:
        with pytest.raises(CanSetupError) as e:
            p.rig.connect()
    finally:
        p.close()
    return str(e.value)


@pytest.mark.parametrize("eds,name", [
    (False, "TPDO1 mapping parameter"),  # no EDS: the start-up's own table of names
    (True, "TPDO1 mapping parameter: Mapped object 2")])  # the EDS's, down to the sub-index
def test_startup_sdo_abort_names_the_object_and_the_code(eds, name):
    from exotrial.sim.drive_eds import EDS_PATH

    settings = SETTINGS.model_copy(update={"eds": str(EDS_PATH)}) if eds else SETTINGS
    assert connect_fails(Pair(drive_cls=AbortsMapping, settings=settings)) == (
        f"drive 1: writing {name} (0x1A00:02) failed: Code 0x06010000, Unsupported access to "
        "an object")


def test_the_drive_refuses_what_cia301_forbids(pair):
    """The simulated drive enforces the rules the start-up must follow (so a wrong order
    fails here as on a real drive): mapping while the PDO is valid, PDO parameters while
    OPERATIONAL, unknown and read-only objects."""
    sdo = pair.rig.node.sdo
    from canopen.sdo.exceptions import SdoAbortedError

    with pair.rig.receiving_sdo():  # once up, the rig's loop reads the bus: SDO needs this
        _refusals(pair, sdo, SdoAbortedError)


def _refusals(pair, sdo, SdoAbortedError):
    cases = [((0x1A00, 0, b"\0"), 0x08000022),  # operational: no PDO configuration
             ((0x2000, 0, b"\0"), 0x06020000), ((0x6061, 0, b"\x0a"), 0x06010002)]
    for (index, sub, data), code in cases:
        with pytest.raises(SdoAbortedError) as e:
            sdo.download(index, sub, data)
        assert e.value.code == code
    pair.rig.node.nmt.send_command(0x80)  # pre-operational
    time.sleep(0.01)
    with pytest.raises(SdoAbortedError) as e:  # TPDO1 still valid: its mapping is locked
        sdo.download(0x1A00, 0, b"\0")
    assert e.value.code == 0x06010000
    sdo.download(0x1800, 1, struct.pack("<I", 0x181 | 0x80000000))
    with pytest.raises(SdoAbortedError) as e:  # invalid, but the count is not 0 yet
        sdo.download(0x1A00, 1, struct.pack("<I", 0x60410010))
    assert e.value.code == 0x06010000
    sdo.download(0x1A00, 0, b"\0")
    for entry, code in ((0x10180120, 0x06040041),  # the identity: not mappable (its EDS)
                        (0x20000020, 0x06040041)):  # no such object
        with pytest.raises(SdoAbortedError) as e:
            sdo.download(0x1A00, 1, struct.pack("<I", entry))
        assert e.value.code == code
    sdo.download(0x1A00, 3, struct.pack("<I", 0x60640020))  # 16 + 32 + 32 bits: over 8 bytes
    with pytest.raises(SdoAbortedError) as e:
        sdo.download(0x1A00, 0, b"\3")
    assert e.value.code == 0x06040042


def test_startup_configures_pdos_for_sync_and_reads_the_identity(pair):
    od = pair.drive.od
    assert od[(0x1800, 2)] == b"\x01" and od[(0x1400, 2)] == b"\x01"  # every SYNC
    assert struct.unpack("<I", od[(0x1800, 1)])[0] == 0x181  # valid again
    assert od[(0x6061, 0)] == b"\x0a" and od[(0x60C2, 1)] == b"\x01"
    assert struct.unpack("<b", od[(0x60C2, 2)])[0] == -3  # 1 · 10^-3 s
    assert struct.unpack("<h", od[(0x605A, 0)])[0] == 2
    assert pair.rig.identity == {"vendor_id": 0x00EC0001, "product_code": 0x402,
                                 "revision": 0x00010000, "serial": 1}


def test_bus_load_estimate_and_refusal():
    from exotrial.device.can_rig import bus_load, frame_bits, interpolation_period

    assert frame_bits(8) == 135 and frame_bits(0) == 55  # 47 + 64 + 24 stuff bits; SYNC
    assert frame_bits(8, extended=True) == 160  # 67 + 64 + 29 stuff bits: a 29-bit id
    p = Pair()
    sensors = p.rig.plan.frames(1e-3, 5e-3)  # the torque frame every SYNC, the IMU's 200 Hz
    p.close()
    assert sorted(sensors) == [(2, 1000.0, False), (4, 200.0, False)]
    load = bus_load(SETTINGS, 1e-3, sensors)
    assert 5000 < load["frames_per_s"] < 5400 and 0.40 < load["share"] < 0.50
    assert interpolation_period(1e-3) == (1, -3) and interpolation_period(2.5e-4) == (25, -5)
    slow = SETTINGS.model_copy(update={"bitrate": 500_000})
    assert connect_fails(Pair(settings=slow)).startswith("bus load 89% at 500000 bit/s (over 70%)")


@pytest.mark.parametrize("why", ["powered off", "wrong node id"])
def test_a_drive_that_does_not_answer_is_one_line_with_what_to_check(why):
    from exotrial.device.unreachable import rig_error

    settings = SETTINGS.model_copy(update={"node_id": 5} if why == "wrong node id" else {})
    p = Pair(settings=settings)
    if why == "powered off":
        p.drive.inject.add("silent")
    if why == "wrong node id":  # the drive is node 1; the rig file says 5
        p.drive.id = 1
    try:
        with pytest.raises(CanSetupError) as e:
            p.rig.connect()
    finally:
        p.close()
    line = rig_error("rigs/lab.yaml", settings, e.value)  # (the exception itself)
    node = settings.node_id
    assert line == (f"rig rigs/lab.yaml: drive {node}: reading Identity object (0x1018:01) "
                    f"failed: No SDO response received; the drive does not answer: check it "
                    f"is powered, its node id is {node} and the bus runs at 1000000 bit/s "
                    f"with termination")


def test_the_bundled_eds_is_what_the_project_writes_and_canopen_reads_it():
    from canopen.objectdictionary import import_od

    from exotrial.sim.drive_eds import EDS_PATH, FAULT_REACTION_EDS_PATH, WITHOUT, eds_text

    for path in WITHOUT:  # python -m exotrial.sim.drive_eds
        assert path.read_text(encoding="utf-8") == eds_text(path)
    lean = import_od(str(FAULT_REACTION_EDS_PATH), 3)
    assert 0x6007 not in lean and 0x605A not in lean and 0x605E in lean and 0x1029 in lean
    od = import_od(str(EDS_PATH), 3)
    assert od[0x1800][1].default == 0x183 and od[0x6061].access_type == "ro"
    assert od[0x6071].pdo_mappable and not od[0x6502].writable


def _eds_pair(tmp_path, edit):
    from exotrial.sim.drive_eds import EDS_PATH

    eds = tmp_path / "drive.eds"
    eds.write_text(edit(EDS_PATH.read_text(encoding="utf-8")), encoding="utf-8")
    return Pair(settings=SETTINGS.model_copy(update={"eds": str(eds)})), eds


def test_startup_checks_the_drive_against_its_eds(tmp_path):
    """The rig file's EDS names the objects in SDO aborts; the drive's 0x1018 must be the
    EDS's; and it goes into the rig's provenance with its SHA-256."""
    import hashlib

    p, eds = _eds_pair(tmp_path, lambda t: t)
    try:
        p.rig.connect()
        assert p.rig.eds_info == {"eds": str(eds), "eds_sha256": hashlib.sha256(
            eds.read_bytes()).hexdigest()}
    finally:
        p.close()
    wrong, _ = _eds_pair(tmp_path, lambda t: t.replace("VendorNumber=0x00EC0001",
                                                       "VendorNumber=0x000000FB"))
    assert re.search(r"0x1018 reads vendor id 0x00EC0001, its EDS \(.*drive.eds\) says "
                     r"0x000000FB: the wrong EDS", connect_fails(wrong))


def test_startup_refuses_an_eds_without_the_objects_it_needs(tmp_path):
    def drop_60c2(text):
        start = text.index("[60C2]")
        return text[:start] + text[text.index("[6502]"):]

    p, _ = _eds_pair(tmp_path, drop_60c2)
    assert "lacks 0x60C2 (Interpolation time period), which this rig needs" in connect_fails(p)


def test_values_an_eds_leaves_to_the_device(tmp_path):
    """A vendor's EDS may give no DefaultValue for what the device itself knows (maxon's EPOS4
    EDS: 0x1018 and 0x6502): the simulated drive supplies them (identity from [DeviceInfo],
    cyclic synchronous torque in 0x6502) and the rig comes up against it."""
    import functools
    import re

    from canopen.objectdictionary import import_od

    from exotrial.sim.drive_eds import EDS_PATH

    text = EDS_PATH.read_text(encoding="utf-8")
    for section in ("6502", "1018sub1", "1018sub2", "1018sub3", "1018sub4"):
        text = re.sub(rf"(\[{section}\][^\[]*?)DefaultValue=[^\n]*\n", r"\1", text)
    assert "DefaultValue=0x00000380" not in text
    eds = tmp_path / "vendor-like.eds"
    eds.write_text(text, encoding="utf-8")
    p = Pair(drive_cls=functools.partial(SimulatedDrive, eds=eds),
             settings=SETTINGS.model_copy(update={"eds": str(eds)}))
    try:
        p.rig.connect()
        info = import_od(str(eds), 1).device_information
        assert p.rig.identity["vendor_id"] == info.vendor_number
        assert p.rig.identity["product_code"] == info.product_number
        assert p.drive.od[(0x6502, 0)] == struct.pack("<I", 1 << 9)
        assert p.drive.od[(0x6061, 0)] == b"\x0a"
    finally:
        p.close()


def test_the_clock_spins_at_sched_other_where_real_time_tasks_are_throttled(monkeypatch):
    """A loop that never sleeps at SCHED_FIFO is stopped by the kernel's real-time throttling
    for the rest of each second (36-41 ms at t = 0.95 s, measured): it must not ask for it."""
    from exotrial.device import clock


    asked = []
    monkeypatch.setattr(clock, "try_realtime_priority", lambda: asked.append(1) or "FIFO")
    monkeypatch.setattr(clock, "measure_spin", lambda dt: dt)  # sleeps cannot be trusted
    monkeypatch.setattr(clock, "rt_throttled", lambda: True)
    assert clock.choose_clock(1e-3)[0].startswith("SCHED_OTHER") and not asked
    monkeypatch.setattr(clock, "rt_throttled", lambda: False)
    assert clock.choose_clock(1e-3) == ("FIFO", 1e-3)
    monkeypatch.setattr(clock, "measure_spin", lambda dt: 3e-4)  # sleep, then spin 300 µs
    monkeypatch.setattr(clock, "rt_throttled", lambda: True)
    assert clock.choose_clock(1e-3) == ("FIFO", 3e-4)
