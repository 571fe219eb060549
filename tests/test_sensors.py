"""A lab's own sensors, described in the rig file: a DBC-described three-frame CAN IMU, the
torque from a drive object in TPDO2, a CANopen sensor node, a serial Xsens MTi on a pty.

Each runs a trial over can_sim (the host's code against the simulated rig that encodes the
same description) in simulated time and, through the worker, in real time; each source's
stop, freeze, counter fault and invalid status trips SENSOR_STALE; bad sensor files are one
clear error each. The compiled DBC decoders are checked against cantools' own decode on
random frames of every DBC in cantools' test suite (its sdist) and in opendbc (vehicles' DBCs,
its wheel), named in ``EXOTRIAL_CANTOOLS_DBC`` (folders separated by ``os.pathsep``: .ci/run
downloads both), and of the project's files.
"""

from __future__ import annotations

import itertools
import math
import os
import random
import textwrap
import time
from pathlib import Path

import cantools
import pytest

from exotrial.bus.can_settings import CanSettings, CanSetupError
from exotrial.bus.sensors.plan import BUNDLED_DBC
from exotrial.control.controller import Controller
from exotrial.control.params import ControllerParams
from exotrial.device import safety as sf
from exotrial.device.can_sim import can_sim_rig
from exotrial.device.imu import TwoAxisImu
from exotrial.device.rigfile import load_rig
from exotrial.device.safety import Safety, SafetyLimits
from exotrial.device.sensors import step
from exotrial.device.trial import TrialLoop, TrialSpec
from exotrial.protocol.errors import ProtocolError
from exotrial.sim import population
from tests.conftest import ROOT

RIGS = ROOT / "rigs"
FORMS = {"dbc": "can-sim-dbc-imu", "drive": "can-sim-drive-analog",
         "canopen": "can-sim-canopen-amplifier", "serial": "can-sim-serial-mti"}
GROUP = {"dbc": "imu", "drive": "torque", "canopen": "torque", "serial": "imu"}
_channels = itertools.count()


class Rig:
    """A rig file's CAN rig over can_sim, in-process, with its loop's limits."""

    def __init__(self, name: str):
        self.file = load_rig(name)
        r = self.file
        self.ctl = Controller(r.drive, ControllerParams())  # designed before the bus is up
        can = r.can.model_copy(update={"channel": f"sensors-{next(_channels)}"})
        two = r.imu.mode == "two_axis_linear"
        self.rig, self.drive = can_sim_rig(can, r.plant_truth(), population.draw(1), 1e-3,
                                           1, two, r.sensors.sources(), r.drive.imu_rate_hz)
        self.loop_rig = TwoAxisImu(self.rig, r.imu.radius_m) if two else self.rig
        self.limits = SafetyLimits(imu_max_age_s=r.sensors.imu_max_age_periods
                                   / r.drive.imu_rate_hz)

    def trial(self, seconds: float = 1.0):
        spec = TrialSpec(seconds, True, False, ((0.0, -0.1),), 0.0, 1.0)
        loop = TrialLoop(spec, self.loop_rig, self.ctl, Safety(self.limits, 1e-3), 1e-3)
        run(loop, self.serial)
        self.rig.disable()
        return loop

    @property
    def serial(self) -> bool:
        """A serial feed: its packets reach the hub through a reader thread on the wall
        clock, so its loop keeps the wall clock's pace (unpaced, 13 simulated ms are ~1 ms of
        wall time, and a busy machine's scheduling made the IMU stale)."""
        return any(s.source == "serial" for s in
                   (getattr(self.file.sensors, q) for q in self.file.sensors.sources()))

    def close(self):
        self.drive.shutdown()
        self.rig.close()


def run(loop: TrialLoop, paced: bool) -> None:
    """Tick to the end or a trip; ``paced``: at the 1 kHz wall clock."""
    from exotrial.device.clock import wait_until

    deadline = time.perf_counter()
    while not loop.done and loop.safety.tripped is None:
        if paced:
            deadline += loop.dt
            wait_until(deadline, 0.0003)
        loop.tick()


@pytest.fixture(params=list(FORMS))
def form(request):
    """The form's name, and a maker of its rig: made in the test, so that nothing between the
    fixture and the test (pytest-qt's event processing, a garbage collection there) leaves
    the enabled drive without its host's heartbeat for longer than its 50 ms consumer time."""
    made = []

    def make():
        made.append(Rig(FORMS[request.param]))
        return made[-1]

    yield request.param, make
    for r in made:
        r.close()


def test_each_form_runs_a_trial_in_simulated_time(form):
    name, make = form
    r = make()
    loop = r.trial(1.0)
    assert loop.safety.tripped is None and loop.k == 1000, loop.safety.tripped
    summary = r.rig.hub.summary()
    assert summary["sources"]["torque"]["source"] == {"dbc": "exotrial frames", "drive": "drive",
                                                      "canopen": "canopen",
                                                      "serial": "exotrial frames"}[name]
    assert not summary["rejected"], summary["rejected"]
    fresh = loop.fresh
    assert fresh["torque_new"] == 1000  # a new torque value every period
    rate = r.file.drive.imu_rate_hz
    assert abs(fresh["imu_new"] - rate) <= 2, fresh  # the IMU's samples at its rate


def _fault(r: Rig, group: str, kind: str, at: float = 0.3):
    """The fault from ``at`` s of the trial on; returns the loop and how long after the fault
    (on the simulated world's clock, which the loop's trial time follows tick by tick) the
    loop tripped."""
    spec = TrialSpec(1.0, True, False, ((0.0, -0.1),), 0.0, 1.0)
    loop = TrialLoop(spec, r.loop_rig, r.ctl, Safety(r.limits, 1e-3), 1e-3)
    world = r.drive.rig
    r.drive.sensor_faults[group] = (kind, world.k * 1e-3 + at)
    start = world.k
    run(loop, r.serial)
    r.rig.disable()
    return loop, (world.k - start) * 1e-3 - at


@pytest.mark.parametrize("kind", ["stop", "freeze", "counter", "invalid"])
@pytest.mark.hazard("stale-sensor")
def test_each_source_fault_trips_sensor_stale(form, kind):
    name, make = form
    r = make()
    if kind == "counter" and name in ("drive", "canopen"):
        kind = "stop"  # a PDO carries no counter: its loss is the stop, tested as such
    loop, after = _fault(r, GROUP[name], kind)
    trip = loop.safety.tripped
    assert trip is not None and trip.code == sf.SENSOR_STALE, (name, kind, trip)
    label = "torque sensor" if GROUP[name] == "torque" else "IMU"
    assert trip.detail.startswith(label), trip.detail
    # within the rig file's limit (a frozen analog input: its stuck_ms, 50 ms) of the fault
    limit = 0.003 if GROUP[name] == "torque" else r.limits.imu_max_age_s
    if kind == "freeze" and name in ("drive", "canopen"):
        limit = 0.05 + 0.003
    assert 0.0 < after <= limit + 1.0 / r.file.drive.imu_rate_hz + 0.003, after
    assert r.rig.tau == 0.0


def test_a_damaged_serial_line_and_a_cut_cable_are_stale():
    r = Rig(FORMS["serial"])
    try:
        loop, after = _fault(r, "imu", "checksum")
        assert loop.safety.tripped.code == sf.SENSOR_STALE and after > 0
        assert r.rig.hub.serial[0].reader.bad > 0  # damaged packets counted, never taken
    finally:
        r.close()
    r = Rig(FORMS["serial"])
    try:
        mti = next(iter(r.drive.outputs.mtis.values()))
        spec = TrialSpec(1.0, True, False, ((0.0, -0.1),), 0.0, 1.0)
        loop = TrialLoop(spec, r.loop_rig, r.ctl, Safety(r.limits, 1e-3), 1e-3)
        for _ in range(300):
            loop.tick()
        mti.cut()
        while not loop.done and loop.safety.tripped is None:
            loop.tick()
        assert loop.safety.tripped.code == sf.SENSOR_STALE
        assert loop.safety.tripped.t <= 0.3 + r.limits.imu_max_age_s + 0.0065
    finally:
        r.rig.disable()
        r.close()


@pytest.mark.hazard("bus-loss")
def test_a_sensor_node_that_goes_silent_is_a_fault_within_three_heartbeats():
    r = Rig(FORMS["canopen"])
    try:
        node = r.drive.outputs.nodes[5]
        spec = TrialSpec(30.0, True, False, ((0.0, -0.1),), 0.0, 1.0)
        loop = TrialLoop(spec, r.loop_rig, r.ctl, Safety(r.limits, 1e-3), 1e-3)
        node.inject.add("no_heartbeat")
        silent = time.monotonic()  # heartbeats are on the wall clock: 3 x 100 ms
        while not loop.done and loop.safety.tripped is None and time.monotonic() - silent < 2:
            loop.tick()
        assert time.monotonic() - silent < 0.3 + 0.15
        assert loop.safety.tripped.code == sf.RIG
        assert "sensor node 5's heartbeat lost" in loop.safety.tripped.detail
    finally:
        r.rig.disable()
        r.close()


def test_the_start_up_configured_tpdo2_and_the_sensor_node_as_cia301_says():
    r = Rig(FORMS["drive"])
    try:
        od = r.drive.od
        assert od[(0x1A01, 0)] == b"\x01" and od[(0x1A01, 1)] == (0x31600110).to_bytes(4, "little")
        assert int.from_bytes(od[(0x1801, 1)], "little") == 0x281 and od[(0x1801, 2)] == b"\x01"
    finally:
        r.close()
    r = Rig(FORMS["canopen"])
    try:
        node = r.drive.outputs.nodes[5]
        entry = (0x71300110).to_bytes(4, "little")
        assert node.nmt == "OPERATIONAL" and node.od[(0x1A00, 1)] == entry
        assert int.from_bytes(node.od[(0x1017, 0)], "little") == 100
        assert r.rig.sensor_identity[5]["product_code"] == 0x404
    finally:
        r.close()


def test_in_real_time_the_cycles_before_a_trial_are_paced_at_the_period(form):
    """A sensor on its own clock (an MTi, a CAN IMU) sends by the wall clock: the presence
    check before enabling counts its samples over ``presence_ms`` of real time, not over as
    many SYNCs answered back to back (which left an MTi at 6 of its 20 samples)."""
    name, make = form
    r = make()
    r.rig.simulated_time = False
    start, syncs = time.perf_counter(), r.rig._cycle
    r.rig.start_trial(coupled=True, sprint=False)
    took, syncs = time.perf_counter() - start, r.rig._cycle - syncs
    assert r.rig.fault is None and r.rig.enabled, r.rig.fault
    assert took >= r.rig.cfg.presence_ms / 1000.0 - 1e-3, took
    # the enabling's transitions too: no faster than the SYNC period the drive was given
    assert syncs >= r.rig.cfg.presence_ms / 1000.0 / r.rig.dt
    assert syncs <= took / r.rig.dt + 1, (syncs, took)
    r.rig.disable()


def _fixed_mapping_node(tmp_path: Path, default: str) -> Path:
    """The amplifier's EDS with its TPDO1 mapping fixed (read-only), carrying ``default``, as a
    simple sensor's is; a rig file naming 0x7130:01 on it."""
    eds = ROOT / "exotrial" / "bundled" / "eds" / "exotrial-sim-amplifier.eds"
    text, out = eds.read_text(encoding="utf-8").split("\n"), []
    section = ""
    for line in text:
        if line.startswith("["):
            section = line
        if section.startswith("[1A00") and line.startswith("AccessType="):
            line = "AccessType=ro"
        if section == "[1A00sub1]" and line.startswith("DefaultValue="):
            line = f"DefaultValue={default}"
        out.append(line)
    (tmp_path / "fixed.eds").write_text("\n".join(out), encoding="utf-8")
    rig = tmp_path / "fixed.yaml"
    rig.write_text("name: fixed\nbackend: can_sim\ncan:\n  interface: virtual\n"
                   f"  channel: fixed-{next(_channels)}\nsensors:\n  torque: {{source: canopen, "
                   "node_id: 5, eds: fixed.eds, object: '0x7130:01', scale: 0.002}\n")
    return rig


def test_a_sensor_node_with_a_fixed_mapping_is_used_as_it_is(tmp_path):
    """A node whose TPDO1 mapping its EDS makes read-only: used as it is when it carries the
    object the rig file names (its transmission type still set to every SYNC), refused in one
    message naming what it carries when it does not."""
    r = Rig(str(_fixed_mapping_node(tmp_path, "0x71300110")))
    try:
        node = r.drive.outputs.nodes[5]
        assert node.od[(0x1800, 2)] == b"\x01" and node.nmt == "OPERATIONAL"
        loop = r.trial(0.3)
        assert loop.safety.tripped is None and loop.fresh["torque_new"] == 300
    finally:
        r.close()
    with pytest.raises(CanSetupError, match=r"sensor node 5: its TPDO1 mapping parameter "
                       r"\(0x1A00\) is fixed \(read-only in its EDS\) and carries 0x7130:02; "
                       r"the rig file asks for 0x7130:01"):
        Rig(str(_fixed_mapping_node(tmp_path, "0x71300210")))


# ---- real time, through the worker -------------------------------------------------------
@pytest.mark.parametrize("name", list(FORMS))
def test_each_form_runs_a_real_time_trial_through_the_worker(name):
    from exotrial.device.config import safety_limits, worker_config
    from tests.test_worker import run_trial_rt

    rig = load_rig(FORMS[name])
    ctl = ControllerParams()
    cfg = worker_config(rig, ctl, safety_limits(rig, ctl, 20.0, -1.0, 1.4, 12.0), 1,
                        "realtime")
    cfg.can = {**cfg.can.model_dump(), "channel": f"rt-{name}"}
    data, info = run_trial_rt(cfg, TrialSpec(1.5, True, False, ((0.0, -0.12),), 0.0, 1.0))
    assert info.done and info.fault == "", info.fault
    assert data.shape[0] == 1500 and info.fresh["torque_new"] >= 1450
    feeds = info.sensors["feeds"]
    rate = rig.drive.imu_rate_hz
    imu_feed = info.sensors["sources"]["gyro"]["feed"]
    assert abs(feeds[imu_feed]["rate_hz"] / rate - 1) < 0.1, feeds


# ---- the descriptions: one clear error each -------------------------------------------------
def _rig(tmp_path: Path, sensors: str, extra: str = "", dbc: str | None = None) -> Path:
    if dbc is not None:
        (tmp_path / "lab.dbc").write_text(dbc)
    text = "name: lab\nbackend: can_sim\ncan:\n  interface: virtual\n"
    if "imu_rate_hz" not in extra and dbc is not None and "drive:" not in extra:
        extra = "drive: {imu_rate_hz: 100}\n" + extra
    text += "  dbc: lab.dbc\n" if dbc is not None else ""
    text += extra + "sensors:\n" + textwrap.indent(textwrap.dedent(sensors), "  ")
    (tmp_path / "rig.yaml").write_text(text)
    return tmp_path / "rig.yaml"


GOOD_DBC = (RIGS / "imu-3frame.dbc").read_text()
BAD = {
    "dbc_syntax": ("gyro: {source: can, signal: IMU_TX1.YawRate}\n",
                   GOOD_DBC.replace("BO_ 380 IMU_TX3: 8 IMU", "BO_ 380 IMU_TX3 8 IMU"),
                   ["lab.dbc:", "not a DBC file cantools can read"]),
    "message": ("gyro: {source: can, signal: IMU_TX9.YawRate}\n", GOOD_DBC,
                ["no message IMU_TX9", "did you mean", "IMU_TX1"]),
    "signal": ("gyro: {source: can, signal: IMU_TX1.YawRat}\n", GOOD_DBC,
               ["has no signal YawRat", "YawRate", "lab.dbc:16"]),
    "unit": ("gyro: {source: can, signal: IMU_TX1.AY}\n", GOOD_DBC,
             ["'g' cannot be converted to rad/s"]),
    "object": ("torque: {source: drive, object: '0x3161:01', scale: 0.005}\n", None,
               ["has no object 0x3161:01"]),
    "mappable": ("torque: {source: drive, object: '0x6060', scale: 0.005}\n", None,
                 ["0x6060 (Modes of operation)", "is not PDO-mappable"]),
    "too_long": ("torque: {source: canopen, node_id: 5, eds: %s, object: '0x6130:01', "
                 "scale: 1}\n", None, None),
    "no_dbc": ("gyro: {source: can, signal: IMU_TX1.YawRate}\n", None,
               ["source can needs the bus's DBC"]),
}


@pytest.mark.parametrize("case", list(BAD))
def test_a_bad_sensor_file_is_one_clear_error(tmp_path, case, capsys):
    from exotrial.cli.run import main

    sensors, dbc, words = BAD[case]
    if case == "too_long":  # 32 + 32 bits from the node, then 16 more: over 64
        eds = ROOT / "exotrial" / "bundled" / "eds" / "exotrial-sim-amplifier.eds"
        sensors = (f"torque: {{source: canopen, node_id: 5, eds: {eds}, object: '0x6130:01', "
                   "scale: 1}\n")
        extra = ""
        path = _rig(tmp_path, sensors, extra)
        # the torque's node also carries the gyro (REAL32) and the acceleration (INTEGER16)
        text = path.read_text() + (f"  gyro: {{source: canopen, node_id: 5, eds: {eds}, "
                                   "object: '0x6130:01', scale: 1}\n"
                                   f"  acc: {{source: canopen, node_id: 5, eds: {eds}, "
                                   "object: '0x7130:01', scale: 1}\n")
        path.write_text(text)
        words = ["TPDO1 of node 5 would carry 80 bits", "over CiA 301's 64"]
    else:
        path = _rig(tmp_path, sensors, "", dbc)
    with pytest.raises(ProtocolError) as e:
        load_rig(path)
    text = str(e.value)
    assert f"{path}:" in text, text  # the rig file and its line
    for w in words:
        assert w in text, text
    assert main(["--check", str(path)]) != 0
    out = capsys.readouterr().out
    assert "INVALID" in out and "Traceback" not in out


@pytest.mark.parametrize("unit, kind, factor", [
    ("deg/s", "angular_rate", math.pi / 180), ("Deg/s", "angular_rate", math.pi / 180),
    ("°/sec", "angular_rate", math.pi / 180), ("º/s", "angular_rate", math.pi / 180),
    ("dps", "angular_rate", math.pi / 180), ("rad/s", "angular_rate", 1.0),
    ("rpm", "angular_rate", math.pi / 30), ("rad/s²", "angular_acceleration", 1.0),
    ("deg/s/s", "angular_acceleration", math.pi / 180), ("m/s^2", "linear_acceleration", 1.0),
    ("m/s**2", "linear_acceleration", 1.0), ("m s-2", "linear_acceleration", 1.0),
    ("g", "linear_acceleration", 9.80665), ("G", "linear_acceleration", 9.80665),
    ("mg", "linear_acceleration", 9.80665e-3), ("Nm", "torque", 1.0), ("N-m", "torque", 1.0),
    ("N⋅m", "torque", 1.0), ("N·m", "torque", 1.0), ("mNm", "torque", 1e-3),
    ("Nmm", "torque", 1e-3), ("Unit_DegreOfArcPerSecon", "angular_rate", math.pi / 180),
    ("Unit_MeterPerSeconSquar", "linear_acceleration", 1.0),
    ("Unit_PerCentOfForceOfGravi", "linear_acceleration", 0.0980665),
    ("Unit_centiNewtoMeter", "torque", 0.01), ("deg/sec^2", "angular_acceleration",
                                               math.pi / 180),
])
def test_units_spelled_as_dbc_files_spell_them_convert_to_si(unit, kind, factor):
    from exotrial.bus.sensors import units

    assert units.si_factor(unit, kind) == (pytest.approx(factor), kind)
    assert all(len(units._FOLDED[k]) == len(units.UNITS[k]) for k in units.UNITS)  # no
    # two spellings differ by case alone, so folding the case loses none


def test_a_voltage_torque_needs_a_scale_and_an_unknown_unit_is_named():
    from exotrial.bus.sensors import units

    assert units.si_factor("mV", "torque", scaled=True) == (1e-3, "voltage")
    assert units.si_factor("μV", "torque", scaled=True) == (1e-6, "voltage")  # Greek mu
    with pytest.raises(units.UnitError, match="is a voltage: give the amplifier's N·m per V"):
        units.si_factor("V", "torque")
    with pytest.raises(units.UnitError, match="'furlong/s' cannot be converted to rad/s"):
        units.si_factor("furlong/s", "angular_rate")


def test_a_dbc_cycle_time_other_than_the_imu_rate_is_refused(tmp_path):
    path = _rig(tmp_path, "gyro: {source: can, signal: IMU_TX1.YawRate}\n", "drive: {}\n",
                GOOD_DBC)
    with pytest.raises(ProtocolError) as e:  # the DBC's 10 ms, the default 200 Hz
        load_rig(path)
    assert "IMU_TX1 is sent every 10 ms (GenMsgCycleTime" in str(e.value)
    assert "imu_rate_hz: 100" in str(e.value)


def test_a_sensor_that_would_saturate_is_reported(tmp_path, capsys):
    from exotrial.cli.run import main

    narrow = GOOD_DBC.replace("(0.04,-1310.72) [-1310.72|1310.68]",
                              "(0.005,-163.84) [-163.84|163.83]")  # MM5.10-like: ±163 °/s
    path = _rig(tmp_path, "gyro: {source: can, signal: IMU_TX1.YawRate}\n", "", narrow)
    assert main(["--check", str(path)]) == 0
    out = capsys.readouterr().out
    assert "WARNING: gyro (IMU_TX1.YawRate" in out and "the velocity limit is ±12" in out


@pytest.mark.hazard("implausible-sensor")
def test_a_value_at_its_range_end_is_not_a_measurement():
    r = Rig(FORMS["dbc"])
    try:
        m = next(m for m in r.rig.plan.messages.values() if m.name == "IMU_TX1")
        values = dict(m.defaults, YawRate=1310.68, MsgCounter=1)
        data = m.message.encode(values, scaling=True)
        at = r.rig.hub.at["gyro"]
        r.rig.hub.on_frame(m.key, data)
        assert r.rig.hub.at["gyro"] == at  # not taken
        assert any("range's end" in k for k in r.rig.hub.rejected)
    finally:
        r.close()


# ---- the compiled decoders against cantools' own decode ---------------------------------------
def _dbc_files() -> list[Path]:
    files = [BUNDLED_DBC, RIGS / "imu-3frame.dbc"]
    for corpus in os.environ.get("EXOTRIAL_CANTOOLS_DBC", "").split(os.pathsep):
        if corpus:
            files += sorted(Path(corpus).glob("*.dbc"))
    return files


def test_the_cantools_corpus_is_checked_in_ci():
    if os.environ.get("CI_CANTOOLS_REQUIRED"):
        assert len(_dbc_files()) > 140, "EXOTRIAL_CANTOOLS_DBC names no corpus (or one)"


def _step_tables(msg):
    """One message's step tables, every signal the step reads a quantity (and a group) of its
    own, in DBC units over its whole range; the signals it refuses, by name."""
    from types import SimpleNamespace

    from exotrial.bus.sensors.plan import MessagePlan, SignalPlan
    from exotrial.device.sensors import tables

    m = MessagePlan(msg.name, 0, msg.length, msg, "")
    sigs, refused = [], []
    for sig in msg.signals:
        try:
            tables.readable(m, sig)
            if sig.multiplexer_signal:  # its multiplexers must be readable too
                tables.readable(m, msg.get_signal_by_name(sig.multiplexer_signal))
            sigs.append(sig)
        except tables.TableError:
            refused.append(sig.name)
    if not sigs:
        return None, sigs, refused
    m.group = sigs[0].name
    m.signals = [SignalPlan(s.name, s.name, s, 1.0, 1.0, 0.0, -math.inf, math.inf) for s in sigs]
    plan = SimpleNamespace(channels={s.name: None for s in sigs}, messages={0: m},
                           groups={s.name: [s.name] for s in sigs})
    return tables.build(plan, [], 1e-3), sigs, refused


def _step_decode(t, data: bytes) -> tuple[dict, bool]:
    """The step's reading of one frame: each quantity's value if the frame carried it, and
    whether the frame was rejected (a value at its range's end: here, a float not finite)."""
    I, F = t.I, t.F  # noqa: E741
    before = int(step.view(I, F).reasons.sum())
    step.begin(I, F, 0.0)
    step.frame(I, F, 0, data, 0.0)
    h = step.view(I, F)
    cycle = int(I[step.Head.CYCLE])
    got = {q: float(h.values[k]) for k, q in enumerate(t.quantities) if h.at[k] == cycle}
    return got, int(h.reasons.sum()) > before


@pytest.mark.parametrize("path", _dbc_files(), ids=lambda p: p.name)
def test_the_step_decodes_as_cantools_does(path):
    """The compiled step, the one decoder, against cantools' own decode on random frames of
    every DBC here and in CI's corpus (cantools' test files, opendbc): integers, floats,
    multiplexed signals. A signal it cannot read is refused when the tables are built."""
    try:
        db = cantools.database.load_file(str(path), database_format="dbc", strict=False)
    except Exception:  # noqa: BLE001 - files cantools itself rejects (its own error tests)
        pytest.skip("cantools does not load it")
    rng = random.Random(path.name)
    checked = 0
    for msg in db.messages:
        if msg.length == 0 or msg.length > 64:
            continue
        t, sigs, _ = _step_tables(msg)
        if t is None:
            continue
        for _ in range(20):
            data = bytes(rng.getrandbits(8) for _ in range(msg.length))
            try:
                ref = msg.decode(data, decode_choices=False, scaling=True, allow_truncated=False,
                                 allow_excess=True)
            except Exception:  # noqa: BLE001 - a multiplexer value the DBC does not list
                continue
            got, rejected = _step_decode(t, data)
            if rejected:  # a float the frame carried was not a number
                assert any(not math.isfinite(ref[s.name]) for s in sigs if s.name in ref), (
                    msg.name)
                continue
            for s in sigs:
                assert (s.name in got) == (s.name in ref), (path.name, msg.name, s.name)
                if s.name in ref:
                    assert got[s.name] == pytest.approx(ref[s.name], rel=1e-9, abs=1e-9), (
                        msg.name, s.name)
                    checked += 1
    if not checked:
        pytest.skip("no signal cantools decodes from random frames (empty or multiplexed "
                    "on values the file does not list)")


_FLOATS_AND_MUX = """VERSION ""

BU_: IMU

BO_ 291 IMU_DATA: 8 IMU
 SG_ MODE M : 0|8@1+ (1,0) [0|0] "" Vector__XXX
 SG_ GYRO m1 : 8|32@1- (1,0) [0|0] "rad/s" Vector__XXX
 SG_ ACC m2 : 8|32@1- (0.5,1) [0|0] "rad/s^2" Vector__XXX
 SG_ TEMP m2 : 40|16@1- (1,0) [0|0] "degC" Vector__XXX

BO_ 292 TORQUE_D: 8 IMU
 SG_ TAU : 7|64@0- (1,0) [0|0] "Nm" Vector__XXX

SIG_VALTYPE_ 291 GYRO : 1;
SIG_VALTYPE_ 291 ACC : 1;
SIG_VALTYPE_ 292 TAU : 2;
"""


def test_floats_and_multiplexed_signals_are_the_steps_too(tmp_path):
    """A float32 and a multiplexed float32 little endian, a big-endian float64: decoded by
    the compiled step as cantools decodes them; a frame whose multiplexer selects another
    signal leaves that signal's value and age alone."""
    path = tmp_path / "floats.dbc"
    path.write_text(_FLOATS_AND_MUX)
    db = cantools.database.load_file(str(path))
    imu, tq = db.get_message_by_name("IMU_DATA"), db.get_message_by_name("TORQUE_D")
    t, sigs, refused = _step_tables(imu)
    assert not refused and {s.name for s in sigs} == {"MODE", "GYRO", "ACC", "TEMP"}
    got, rejected = _step_decode(t, imu.encode({"MODE": 1, "GYRO": -1.25}, strict=False))
    assert not rejected and got == {"MODE": 1.0, "GYRO": -1.25}
    got, _ = _step_decode(t, imu.encode({"MODE": 2, "ACC": 3.5, "TEMP": -4}, strict=False))
    assert got == {"MODE": 2.0, "ACC": 3.5, "TEMP": -4.0}
    t, sigs, _ = _step_tables(tq)
    value = -1.0 / 3.0
    got, _ = _step_decode(t, tq.encode({"TAU": value}))
    assert got == {"TAU": value}  # exact: a binary64 read bit for bit


# ---- Xbus ---------------------------------------------------------------------------------------
def test_xbus_packets_parse_resynchronise_and_read_every_number_format():
    import struct

    from exotrial.bus.sensors import xbus

    pk = xbus.mtdata2(41, (0.5, -9.81, 0.25), (1.5, -2.0, 3.25), status=1 << 12)
    damaged = pk[:-1] + bytes([(pk[-1] + 1) & 0xFF])
    reader = xbus.PacketReader()
    stream = b"\x00\xfa\x12" + damaged + pk[:7]
    got = reader.feed(stream) + reader.feed(pk[7:])  # split across two reads
    assert len(got) == 1 and reader.bad == 1
    p = xbus.parse_mtdata2(got[0])
    assert p["counter"] == 41 and p["status"] == 1 << 12
    assert p["rate_of_turn"] == (1.5, -2.0, 3.25) and p["acceleration"][1] == pytest.approx(-9.81)
    layout = xbus.layout_of(got[0])
    assert xbus.parse_with(got[0], layout) == p  # the fixed-offset path reads the same
    fixed = struct.pack(">3i", *(round(v * 2**20) for v in (1.5, -2.0, 0.125)))
    assert xbus.parse_mtdata2(struct.pack(">HB", 0x8021, 12) + fixed)["rate_of_turn"] == (
        1.5, -2.0, 0.125)
    fp1632 = b"".join(struct.pack(">Ih", frac, whole) for frac, whole in
                      ((1 << 31, 1), (0, -2), (1 << 30, 0)))  # 1.5, -2.0, 0.25
    assert xbus.parse_mtdata2(struct.pack(">HB", 0x4022, 18) + fp1632)["acceleration"] == (
        1.5, -2.0, 0.25)
    dbl = struct.pack(">3d", 0.1, 0.2, 0.3)
    assert xbus.parse_mtdata2(struct.pack(">HB", 0x8023, 24) + dbl)["rate_of_turn"] == (
        0.1, 0.2, 0.3)
    long = xbus.packet([(0x8020, b"\0" * 12)] * 30)  # over 254 bytes: the extended length
    assert long[3] == 0xFF and len(xbus.PacketReader().feed(long)) == 1


#: MTData2 data recorded from a real MTi-300 (firmware 1.8.2) with Xsens MT Manager, and MT
#: Manager's own decoding of it (a public "XSens Golden Packets" reference): eleven items, of
#: which the loop reads four; the second was taken in a hard shake, its StatusWord flagging the
#: accelerometer's z and the gyroscope's y (-10.3 rad/s, past the MTi-300's 450 deg/s) clipped
_MTI_300 = [
    ("1020 02 A655 1060 04 0057472E 2010 10 3F7F7DC4BC10107D3BA15770BD7EC656"
     " 4020 0C BDA21AF8BE2A8E96411D27A2 4010 0C B94FC800B9DA24003CC92880"
     " 4030 0C 3C02C89C3C35F6C83CDB0C00 8020 0C BBB17D81BB9632003C01E841"
     " 8030 10 3F800000B6E33001B6C0400037264800 C020 0C BE999C243FB61B563F166AEB"
     " 3010 04 000186DE E020 04 00400003",
     42581, (-0.07915300, -0.16655955, 9.82217598), (-0.00541657, -0.00458360, 0.00792891),
     set()),
    ("1020 02 FB85 1060 04 01A498DE 2010 10 3F2A1463BED7EFA73CDEE5083F1DCEC9"
     " 4020 0C C1F246C3C1ECE076C28F853F 4010 0C BD932CCCBD920A16BE3A6EEC"
     " 4030 0C 42519464C27B5A5AC1CCC0AE 8020 0C 40854D6DC125559EC0908E1F"
     " 8030 10 3F7FF8983BAA9EE5BC539EC0BBB9060C C020 0C 3EDC7439BE752B483FAF9A3F"
     " 3010 04 000186DE E020 04 00481401",
     64389, (-30.28455162, -29.60960007, -71.76024628), (4.16570139, -10.33340263, -4.51734877),
     {("acceleration", "z"), ("rate_of_turn", "y")}),
]


@pytest.mark.parametrize("hexdata,counter,acc,gyro,clipped", _MTI_300)
def test_xbus_reads_what_a_real_mti_sent(hexdata, counter, acc, gyro, clipped):
    from exotrial.bus.sensors import xbus

    data = bytes.fromhex(hexdata)
    pk = bytes([xbus.PREAMBLE, xbus.BUS_ID, xbus.MTDATA2, len(data)]) + data
    pk += bytes([(-sum(pk[1:])) & 0xFF])  # the checksum, as the MTi computes it
    assert xbus.PacketReader().feed(pk) == [data]
    for p in (xbus.parse_mtdata2(data), xbus.parse_with(data, xbus.layout_of(data))):
        assert p["counter"] == counter
        assert p["acceleration"] == pytest.approx(acc, abs=1e-7)
        assert p["rate_of_turn"] == pytest.approx(gyro, abs=1e-7)
        assert {k for k, bit in xbus.CLIP_BIT.items() if p["status"] >> bit & 1} == clipped


def test_bus_options_pass_through_and_the_bus_is_recorded():
    from exotrial.bus.can_settings import CanSettings
    from exotrial.device.can_rig import CanRig

    s = CanSettings(interface="virtual", channel=f"opts-{next(_channels)}",
                    bus_options={"receive_own_messages": False, "preserve_timestamps": True})
    rig = CanRig(s, 1e-3)
    try:
        assert rig.bus_config["options"] == {"receive_own_messages": False,
                                             "preserve_timestamps": True}
        assert rig.bus_config["interface"] == "virtual" and rig.bus.preserve_timestamps
    finally:
        rig.network.disconnect()


def test_a_session_on_a_lab_dbc_records_its_sensors_and_the_drive_torque(tmp_path):
    """The README's headless session on the DBC rig: the manifest names each sensor's source
    and the DBC's SHA-256; every trial file has the drive's 0x6077 as a channel."""
    import hashlib
    import json
    import subprocess
    import sys

    import h5py

    out = subprocess.run([sys.executable, "-m", "exotrial.cli.run", "--protocol", "demo",
                          "--rig", "can-sim-dbc-imu", "--subject", "s1", "--out", "D"],
                         cwd=tmp_path, capture_output=True, text=True, timeout=300,
                         env={**os.environ, "QT_QPA_PLATFORM": "offscreen"})
    assert out.returncode == 0, out.stderr[-2000:]
    session = next((tmp_path / "D" / "s1").iterdir())
    came_up = json.loads((session / "session.json").read_text())["rig_came_up"]
    dbc = RIGS / "imu-3frame.dbc"
    assert came_up["sensors"]["dbc"]["sha256"] == hashlib.sha256(dbc.read_bytes()).hexdigest()
    assert came_up["sensors"]["sources"]["acc_t"]["where"].startswith("IMU_TX2.AX (frame "
                                                                      "0x18FF2A01")
    assert came_up["bus"]["interface"] == "virtual"
    coupled = 0
    for f in sorted(session.glob("trial-*.h5")):
        with h5py.File(f) as h:
            tau_drive, tau_cmd = h["channels/tau_drive"][:], h["channels/tau_cmd"][:]
            assert h["channels/tau_drive"].attrs["unit"] == "N m"
            if h.attrs["coupled"]:
                coupled += 1
                # 0x6077 answers the SYNC after this tick's RPDO: the command, in per mille
                # of the rated 20 N·m (steps of 0.02)
                assert abs(tau_drive - tau_cmd).max() <= 0.01 + 1e-6
    assert coupled >= 3


_INTERPRETED_RUN = """
import pickle, sys
from exotrial.device.sensors import step
assert not hasattr(step.frame, "py_func"), "numba is compiling: NUMBA_DISABLE_JIT unset"
from tests.sensor_run import random_run
pickle.dump([random_run(name) for name in sys.argv[2:]], open(sys.argv[1], "wb"))
"""
SENSOR_RIGS = ("can-sim", "can-sim-dbc-imu", "can-sim-drive-analog",
               "can-sim-canopen-amplifier", "can-sim-serial-mti")


def test_the_compiled_step_equals_it_interpreted(tmp_path):
    """One decoder: the compiled step against its own source run by the interpreter
    (NUMBA_DISABLE_JIT=1), frame by frame over random frames, wrong lengths, counters that
    complete samples and PDOs held stuck, for every bundled sensor rig: the same values,
    ages, samples, rejections and feed counts. Every path ran."""
    import pickle
    import subprocess
    import sys

    from tests.sensor_run import random_run

    out = tmp_path / "runs.pkl"
    env = {**os.environ, "NUMBA_DISABLE_JIT": "1", "PYTHONPATH": str(ROOT)}
    subprocess.run([sys.executable, "-c", _INTERPRETED_RUN, str(out), *SENSOR_RIGS], env=env,
                   check=True, timeout=600, cwd=ROOT)
    interpreted = pickle.loads(out.read_bytes())
    for name, (ref, _) in zip(SENSOR_RIGS, interpreted, strict=True):
        run, framed = random_run(name)
        for tick, (a, b) in enumerate(zip(run, ref, strict=True)):
            assert a == b, (name, tick)
        value, at, rejected, samples, _, feeds = run[-1]
        assert min(samples[g] for g in framed) > 50 and rejected, name  # all paths ran
        assert all(n > 0 for n in feeds.values()), name
        whys = {k.split()[-1].strip("()") for k in rejected}
        if name == "can-sim-dbc-imu":  # its counted frames: a repeated and a skipped counter
            assert {"frozen", "skipped"} <= whys, rejected
        if name in ("can-sim-drive-analog", "can-sim-canopen-amplifier"):  # PDOs held
            assert any("unchanged for 5 ms" in k for k in rejected), rejected


@pytest.mark.parametrize("glitch", ["one frame", "whole sample", "one frame, then lost"])
def test_every_sample_a_wrong_rolling_counter_costs_is_counted(glitch):
    """The three-frame DBC IMU (two frames carry a counter): a wrong counter on one frame, on
    a whole sample, or on one frame while its partner is lost. The rejection counts add up to
    the samples the hub did not complete (one rejection had been counted where ~9 samples
    were lost)."""
    from canopen.objectdictionary import import_od

    from exotrial.bus.sensors.plan import build_plan
    from exotrial.device.sensors.hub import SensorHub

    r = load_rig("can-sim-dbc-imu")
    od = import_od(str(ROOT / "exotrial/bundled/eds/exotrial-sim-drive.eds"), 1)
    named = {q: getattr(r.sensors, q) for q in r.sensors.sources()}
    plan = build_plan(r.can or CanSettings(), named, r.imu.mode == "two_axis_linear", od)
    counted = [(k, m) for k, m in plan.messages.items() if m.counter]
    assert len(counted) == 2
    fast = SensorHub(plan, 1e-3, [])
    cycles, bad = 60, 30
    for cycle in range(cycles):
        fast.begin_cycle()
        for j, (key, m) in enumerate(counted):
            values = {s.name: 1 << (s.length - 1) for s in m.message.signals}  # mid-range
            for status in m.status:
                values[status.name] = sorted(status.valid)[0]
            count = cycle % m.counter.modulus
            if cycle == bad and (j == 0 or glitch == "whole sample"):
                count = (count + 8) % m.counter.modulus
            if cycle == bad + 1 and j == 1 and glitch == "one frame, then lost":
                continue
            values[m.counter.name] = count
            data = bytes(m.message.encode(values, scaling=False, strict=False))
            fast.on_frame(key, data)
    group = fast.group_of["gyro"]
    lost = cycles - fast.samples[group]  # a sample a lost frame left incomplete included
    assert lost >= 2 and sum(fast.rejected.values()) == lost, dict(fast.rejected)
