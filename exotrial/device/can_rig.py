"""The real rig over CAN: a CiA 402 drive (canopen) plus torque-sensor and IMU frames.

Same calls as the simulated rig (``start_trial``, ``read``, ``write``, ``advance``,
``disable``), so :class:`~exotrial.device.trial.TrialLoop` and the safety run unchanged.

Start-up (:meth:`CanRig.connect`), in the order CiA 301/402 drives require: the bus load
estimated (refused above 70 %); NMT reset communication (pre-operational); the drive's
identity (0x1018) read; 0x6502 must list cyclic synchronous torque; by SDO the heartbeat
producer time, then the drive's reaction to a lost host (drive_watchdog.py: the consumer time
for the host, and 0x6007 or, on a drive without it, its 0x605E fault reaction; 0x605A and
0x1029:01 where present; each read back), the interpolation period (the control period);
each PDO configured as CiA 301 says (COB-ID invalidated, mapping count 0, transmission type
1 = every SYNC, entries, count, COB-ID valid again) and read back; 0x6060 = 10 and 0x6061
polled until it shows 10; **refuse to enable** unless all is as written; NMT start; wait for
the drive's heartbeat. Every SDO abort is reported with the
object's name, its index and the abort code's meaning.

Every tick, from the control loop itself (never a background periodic sender that would keep
the last torque going if the loop froze): RPDO1 (controlword, target torque), SYNC, the host's
heartbeat; then the TPDO1 answer (statusword, position) and the sensor frames of that SYNC.
Once the drive is up, the loop's own thread also reads the bus (canopen's receive thread, which
serves the SDO start-up, is stopped): a frame wakes the loop directly instead of waking a
receive thread that then wakes the loop, two thread hand-offs that cost more than half of a
1 ms period on a 2-core machine (issue 12). Frames waiting at a tick are all read then.

Faults, each ending in the safe state (quick stop, torque 0) with a message: the drive's
heartbeat lost, an EMCY, the statusword fault bit, error frames or bus-off, TPDOs lost several
ticks in a row, the receive thread dead, a transmit that fails (queue full). ``fault`` holds the
message; the trial loop trips on it the same tick.
"""

from __future__ import annotations

import contextlib
import hashlib
import math
import struct
import threading
import time
from pathlib import Path
from typing import Literal

import can
import canopen
from canopen.objectdictionary import ObjectDictionary, ODVariable, import_od
from canopen.sdo.exceptions import SdoError
from pydantic import BaseModel, ConfigDict, Field, model_validator

from . import drive_watchdog

CW_SHUTDOWN, CW_SWITCH_ON, CW_ENABLE, CW_QUICK_STOP, CW_FAULT_RESET = 0x06, 0x07, 0x0F, 0x02, 0x80
SW_FAULT = 0x0008
CST_MODE = 10  # cyclic synchronous torque (CiA 402)
CST_SUPPORTED = 1 << 9  # 0x6502 bit 9: cyclic synchronous torque mode supported
MODE_TIMEOUT_S = 0.5  # 0x6061 must show the mode asked for by then
MAX_BUS_LOAD = 0.70  # above this share of the bit rate the rig refuses (CiA 301 practice)
PDO_INVALID = 0x80000000  # COB-ID bit 31: the PDO does not exist (configurable)
RPDO1 = (0x1400, 0x1600, 0x200, (0x60400010, 0x60710010))  # controlword, target torque
TPDO1 = (0x1800, 0x1A00, 0x180, (0x60410010, 0x60640020, 0x60770010))  # status, position, torque
#: names of the objects the start-up touches (CiA 301, CiA 402), for messages
OBJECT_NAMES = {0x1016: "Consumer heartbeat time", 0x1017: "Producer heartbeat time",
                0x1018: "Identity object", 0x1029: "Error behaviour",
                0x1400: "RPDO1 communication parameter",
                0x1600: "RPDO1 mapping parameter", 0x1800: "TPDO1 communication parameter",
                0x1A00: "TPDO1 mapping parameter", 0x6007: "Abort connection option code",
                0x605A: "Quick stop option code", 0x605E: "Fault reaction option code",
                0x6060: "Modes of operation",
                0x6061: "Modes of operation display", 0x60C2: "Interpolation time period",
                0x6502: "Supported drive modes"}
#: what a drive may lack (CiA 301/402 make them optional): without 0x6007 its reaction to a
#: lost host is its own fault reaction, configured by 0x605E where it has one and verified live
#: at commissioning (device/drive_watchdog.py); 0x1016 is never optional here
OPTIONAL_OBJECTS = (0x1029, 0x6007, 0x605A, 0x605E)
STATE_TIMEOUT_S = 0.1  # a CiA 402 transition the drive has not shown by then is a fault
AXIS_LSB = 0.002  # m/s² per count: the two-axis IMU frame (rig file imu: two_axis_linear)
PRESENCE_SHARE = 0.8  # of the frames expected in the presence window, at least this many


class CanSettings(BaseModel):
    """The CAN part of a rig file."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    interface: str = Field("socketcan", description="python-can interface name.")
    channel: str = Field("can0", description="python-can channel.")
    bitrate: int = Field(1_000_000, gt=0, description="Bit rate, bit/s.")
    node_id: int = Field(1, ge=1, le=127, description="Drive node id.")
    host_id: int = Field(100, ge=1, le=127, description="The host's node id (its heartbeat).")
    rated_torque_Nm: float = Field(20.0, gt=0, description="Torque at 1000 per mille, at the arm.")
    counts_per_rev: int = Field(131072, gt=0, description="Position units per revolution.")
    drive_heartbeat_ms: int = Field(100, ge=10, description="Drive heartbeat producer time.")
    host_heartbeat_timeout_ms: int = Field(
        50, ge=5, description="Drive's consumer time for the host heartbeat: the drive stops "
        "by itself this long after the host loop goes silent.")
    abort_connection_option: int = Field(
        3, ge=1, le=3, description="0x6007 on heartbeat loss: 2 disable voltage, 3 quick stop.")
    torque_frame_id: int = Field(0x300, ge=1, le=0x7FF,
                                 description="Torque sensor frame (int16, 0.01 N·m); 11-bit id.")
    imu_frame_id: int = Field(0x310, ge=1, le=0x7FF, description="IMU frame: int16 0.01 rad/s², "
                              "int16 0.001 rad/s; 11-bit id.")
    lost_tpdo_limit: int = Field(5, ge=1, description="Consecutive ticks without TPDO -> fault.")
    reply_timeout_ms: float = Field(0.8, gt=0, description="Wait for the SYNC answer, ms.")
    imu_period_ms: float = Field(5.0, gt=0, description="The IMU frame's period, ms (MT9 at "
                                 "200 Hz: 5); sets how many frames the presence check expects.")
    sensor_counter: bool = Field(False, description="Sensor frames end in a rolling uint8 "
                                 "counter (torque: byte 2, IMU: byte 4); a repeated or skipped "
                                 "counter is stale data.")
    presence_ms: float = Field(100.0, gt=0, description="Before enabling, every sensor the "
                               "trial needs must deliver frames at its rate for this long.")
    eds: str | None = Field(
        None, description="The drive's EDS or DCF file (CiA 306), relative to the rig file. "
        "Start-up checks it has every object the rig uses, that the drive's identity (0x1018) "
        "is the EDS's, and names each SDO abort's object from it; its SHA-256 goes into the "
        "session manifest. can_sim without it: the simulated drive's own EDS.")
    quick_stop_option: int = Field(
        2, ge=0, le=8, description="0x605A, what the drive does on a quick stop. Default 2: "
        "stop on the quick-stop ramp, then switch on disabled (motor unpowered): the leg "
        "strapped in is left free, never held. 6 would stay in quick stop active.")
    fault_reaction_option: Literal[0, 2] = Field(
        0, description="0x605E, for a drive without 0x6007 (its reaction to a lost host is "
        "then a fault): 0 disable the drive function at once, the motor free (default: the "
        "leg strapped in is left free, never held), or 2 slow down on the quick-stop ramp; "
        "either ends in fault, unpowered (CiA 402).")
    comm_error_behaviour: Literal[0, 2] = Field(
        0, description="0x1029:01, where the drive has it: the NMT state a communication error "
        "(the host's heartbeat lost) leads to: 0 pre-operational (default: its PDOs stop, SDO "
        "stays for diagnosis), 2 stopped. 1 (no change) is not offered.")
    host_loss_margin_ms: float = Field(
        50.0, gt=0, description="The host-loss check (exotrial-rig check) passes when the "
        "drive leaves operation enabled and sends its EMCY within the consumer time "
        "(host_heartbeat_timeout_ms) + this margin.")
    commissioned: str | None = Field(
        None, description="The commissioning record (`exotrial-rig check --out DIR` writes "
        "commissioning-<date-time>.json), relative to the rig file. Needed for a session on "
        "a drive without 0x6007: its reaction to a lost host was measured there; the record "
        "must be of the drive that answers (0x1018 with its serial, the EDS's SHA-256, the "
        "watchdog as configured).")

    @model_validator(mode="after")
    def _ids_distinct(self) -> CanSettings:
        """Sensor frames must not share an id with the drive's or the host's CANopen objects."""
        if self.host_id == self.node_id:
            raise ValueError(f"host_id and node_id are both {self.node_id}: the host's heartbeat "
                             "would pass for the drive's")
        n = self.node_id
        taken = {0x000: "NMT", 0x080: "SYNC/EMCY", 0x080 + n: "the drive's EMCY",
                 0x180 + n: "the drive's TPDO1", 0x200 + n: "the drive's RPDO1",
                 0x580 + n: "the drive's SDO reply", 0x600 + n: "the drive's SDO request",
                 0x700 + n: "the drive's heartbeat", 0x700 + self.host_id: "the host's heartbeat"}
        for name in ("torque_frame_id", "imu_frame_id"):
            cob = getattr(self, name)
            if cob in taken:
                raise ValueError(f"{name} 0x{cob:03x} is {taken[cob]}'s id: choose another")
        if self.torque_frame_id == self.imu_frame_id:
            raise ValueError("torque_frame_id and imu_frame_id are the same frame")
        return self


def cia402_state(statusword: int) -> str:
    """The CiA 402 state the statusword shows (CiA 402-2, table of statusword bits 0-3, 5, 6)."""
    sw = statusword
    for mask, value, name in ((0x4F, 0x00, "not ready to switch on"),
                              (0x4F, 0x40, "switch on disabled"),
                              (0x6F, 0x21, "ready to switch on"), (0x6F, 0x23, "switched on"),
                              (0x6F, 0x27, "operation enabled"), (0x6F, 0x07, "quick stop active"),
                              (0x4F, 0x0F, "fault reaction active"), (0x4F, 0x08, "fault")):
        if sw & mask == value:
            return name
    return f"unknown (0x{sw:04x})"


class CanSetupError(RuntimeError):
    """The drive could not be brought up safely; the message says what and why."""


class CanRig(can.Listener):
    name = "can"

    def __init__(self, settings: CanSettings, dt: float, bus: can.BusABC | None = None):
        self.cfg, self.dt = settings, dt
        #: how long a tick waits for the SYNC's answer; the real-time worker caps it below the
        #: period, so a late answer costs a lost TPDO (counted), never an overrun period
        self.reply_timeout_s = settings.reply_timeout_ms / 1000.0
        self.bus = bus or can.Bus(interface=settings.interface, channel=settings.channel,
                                  bitrate=settings.bitrate)
        self.network = canopen.Network(self.bus)
        #: the drive's object dictionary from its EDS (empty without one: nothing to check)
        self.od = (import_od(settings.eds, settings.node_id) if settings.eds
                   else ObjectDictionary())
        self.eds_info = ({"eds": settings.eds, "eds_sha256": hashlib.sha256(
            Path(settings.eds).read_bytes()).hexdigest()} if settings.eds else {})
        self.node = self.network.add_node(canopen.RemoteNode(settings.node_id, self.od))
        # its receive thread is stopped once the drive is up: a short cycle lets it finish
        # within 10 ms, well inside the drive's heartbeat consumer time
        self.network.NOTIFIER_CYCLE = 0.01
        self.network.connect()
        self.network.notifier.add_listener(self)
        self.fault: str | None = None
        self.enabled = False
        self.coupled = True
        self.tau = 0.0
        self.statusword = 0
        self.theta = self.tau_s = self.acc = self.gyro = 0.0
        self._waited = 0
        self._lost = 0
        self._drive_hb = time.monotonic()
        self._imu_theta = 0.0
        self._reply = threading.Event()  # the SYNC answered (canopen's thread, at connect)
        self._replied = False  # the same, once the loop reads the bus itself
        # the frames that are the same every tick, built once
        self._sync_msg = can.Message(arbitration_id=0x080, is_extended_id=False, data=b"")
        self._beat_msg = can.Message(arbitration_id=0x700 + settings.host_id,
                                     is_extended_id=False, data=b"\x05")
        # freshness: SYNCs sent, and the SYNC count at each sensor's newest good frame
        self._cycle = self._torque_at = self._imu_at = self._pos_at = 0
        #: SYNCs whose TPDO has not come yet: the drive answers them in order, so a TPDO is
        #: this tick's answer only once every older one has arrived (a late answer to the
        #: previous SYNC must never pass for this one's: the observer would see the arm stop)
        self._owed = 0
        self._owed_lock = threading.Lock()  # the loop adds, the receive thread takes away
        self._want_torque = False  # this tick's wait also waits for the torque sensor's frame
        self._counts = {"torque": 0, "imu": 0}  # good frames received, for the presence check
        self._last_counter: dict[str, int | None] = {"torque": None, "imu": None}
        self._resetting = False  # a fault reset is under way: the fault bit is expected
        self._reading = False  # the loop reads the bus (after connect), not canopen's thread
        self.simulation = None  # can_sim only: the simulated drive's rig (the subject's world)
        self.identity: dict = {}  # 0x1018, read at connect
        self.error_history: list[int] | None = None  # 0x1003, read at connect
        self.imu_two_axis = False  # the IMU frame carries two linear axes (rig file imu:)
        self.axes = (0.0, 0.0)
        self.bus_load: dict = {}  # the estimate made at connect
        self.watchdog: dict = {}  # how the drive stops when the host is lost (drive_watchdog)
        self.emcy_log: list[tuple[float, int]] = []  # (monotonic time, code) of each EMCY
        self.drive_nmt: int | None = None  # the NMT state its latest heartbeat reported

    # ---- receive thread (python-can notifier) ---------------------------------------------
    def on_message_received(self, msg: can.Message) -> None:
        c, a, d = self.cfg, msg.arbitration_id, bytes(msg.data)
        if msg.is_error_frame:
            self._set_fault("CAN error frame on the bus")
        elif a == 0x180 + c.node_id and len(d) >= 6:
            sw, pos = struct.unpack_from("<Hi", d)
            self.statusword, self.theta = sw, pos * 2 * math.pi / c.counts_per_rev
            with self._owed_lock:
                self._owed = max(0, self._owed - 1)
                if self._owed == 0:
                    self._pos_at = self._cycle
            self._answered()
            if sw & SW_FAULT and not self._resetting:
                self._set_fault(f"drive statusword fault bit set (0x{sw:04x})")
        elif a == c.torque_frame_id and len(d) >= 2 and self._good("torque", d, 2):
            self.tau_s = struct.unpack_from("<h", d)[0] / 100.0
            self._torque_at = self._cycle
            self._answered()
        elif a == c.imu_frame_id and self.imu_two_axis and len(d) >= 7 and self._good(
                "imu", d, 4):  # f_x, f_y int16 0.002 m/s²; [counter]; gyro int16 at byte 5
            f_x, f_y = struct.unpack_from("<hh", d)
            self.axes = (f_x * AXIS_LSB, f_y * AXIS_LSB)
            self.gyro = struct.unpack_from("<h", d, 5)[0] / 1000.0
            self._imu_at = self._cycle
        elif a == c.imu_frame_id and len(d) >= 4 and self._good("imu", d, 4):
            acc, gyro = struct.unpack_from("<hh", d)
            self.acc, self.gyro = acc / 100.0, gyro / 1000.0
            self._imu_at = self._cycle
        elif a == 0x080 + c.node_id and len(d) >= 2:
            code = struct.unpack_from("<H", d)[0]
            if code:
                self.emcy_log.append((time.monotonic(), code))
                del self.emcy_log[:-100]
                self._set_fault(f"drive EMCY 0x{code:04x}")
        elif a == 0x700 + c.node_id:
            self._drive_hb = time.monotonic()
            self.drive_nmt = d[0] & 0x7F if d else None
            if self._reading and self.drive_nmt not in (5, None) and not self._resetting:
                state = drive_watchdog.NMT_STATES.get(self.drive_nmt, self.drive_nmt)
                self._set_fault(f"drive left NMT operational (its heartbeat says {state})")

    def _answered(self) -> None:
        """Wake the tick once its SYNC is answered: the drive's TPDO and, when the torque
        sensor delivered last tick, its frame too (which arrives first is the bus's choice)."""
        if self._pos_at == self._cycle and (not self._want_torque
                                            or self._torque_at == self._cycle):
            self._replied = True
            if not self._reading:
                self._reply.set()

    def _good(self, sensor: str, d: bytes, at: int) -> bool:
        """A frame is new data unless its rolling counter repeats or skips (when the rig file
        says the frames carry one)."""
        if self.cfg.sensor_counter:
            if len(d) <= at:
                return False
            counter, last = d[at], self._last_counter[sensor]
            self._last_counter[sensor] = counter
            if last is not None and counter != (last + 1) % 256:
                return False
        self._counts[sensor] += 1
        return True

    def sensor_ages(self) -> tuple[float, float, float]:
        """How old the torque sensor's, the IMU's and the drive's position's newest good values
        are, s: the SYNCs sent since each last delivered (0 when it answered the latest)."""
        c = self._cycle
        return ((c - self._torque_at) * self.dt, (c - self._imu_at) * self.dt,
                (c - self._pos_at) * self.dt)

    def on_error(self, exc: Exception) -> None:
        self._set_fault(f"CAN receive thread died: {exc}")

    def _set_fault(self, text: str) -> None:
        if self.fault is None:
            self.fault = text

    # ---- start-up -------------------------------------------------------------------------
    def connect(self, timeout: float = 2.0) -> None:
        """Bring the drive up (see the module docstring); CanSetupError says what failed."""
        c = self.cfg
        self.bus_load = bus_load(c, self.dt)
        if self.bus_load["share"] > MAX_BUS_LOAD:
            raise CanSetupError(f"bus load {self.bus_load['share']:.0%} at {c.bitrate} bit/s "
                                f"(over {MAX_BUS_LOAD:.0%}): raise the bit rate or the period")
        self._check_eds()
        self.node.nmt.send_command(0x82)  # reset communication -> pre-operational
        time.sleep(0.01)
        self.identity = self._identity()
        self._check_identity()
        self.error_history = self._error_history()
        supported = self._read(0x6502, 0, "<I")
        if not supported & CST_SUPPORTED:
            raise CanSetupError(f"drive {c.node_id}: 0x6502 (supported drive modes) reads "
                                f"0x{supported:08x}, without cyclic synchronous torque (bit 9)")
        self._write(0x1017, 0, "<H", c.drive_heartbeat_ms)
        try:  # 0x1016 and the reaction to a lost host, each read back (drive_watchdog.py)
            self.watchdog = drive_watchdog.configure(self)
        except drive_watchdog.WatchdogRefused as e:
            raise CanSetupError(str(e)) from None
        value, exponent = interpolation_period(self.dt)
        self._write(0x60C2, 1, "<B", value)
        self._write(0x60C2, 2, "<b", exponent)
        for comm, mapping, base, entries in (RPDO1, TPDO1):
            self._configure_pdo(comm, mapping, base + c.node_id, entries)
        self._write(0x6060, 0, "<b", CST_MODE)
        self._await_mode(CST_MODE)
        consumer = self._read(0x1016, 1, "<I")  # again, after the PDOs: still the host's
        if consumer & 0xFFFF != c.host_heartbeat_timeout_ms or consumer >> 16 != c.host_id:
            raise CanSetupError(f"drive {c.node_id}: heartbeat consumer read back as "
                                f"0x{consumer:08x}; refusing to enable without it")
        self.node.nmt.send_command(0x01)  # start
        self._drive_hb = 0.0
        deadline = time.monotonic() + timeout
        while self._drive_hb == 0.0:
            self._send_cyclic(CW_SHUTDOWN, 0)  # keep our heartbeat going meanwhile
            if time.monotonic() > deadline:
                raise CanSetupError(f"drive {c.node_id}: no heartbeat after NMT start")
            time.sleep(0.005)
        # from here the loop reads the bus itself (see the module docstring)
        self.network.notifier.stop(timeout=0.1)
        self._reading = True
        self._send_cyclic(CW_SHUTDOWN, 0)
        self._wait_reply()

    def _configure_pdo(self, comm: int, mapping: int, cob_id: int, entries: tuple) -> None:
        """CiA 301 order: invalidate, count 0, transmission type 1 (every SYNC), entries, count,
        validate; then every value read back. By explicit sub-index: canopen's PdoMap.save()
        (2.4) writes no entry at all into a mapping object of type ARRAY (ZeroErr's eDriver
        EDS), as its SDO array's length is read from the drive after it has set it to 0."""
        writes = [(comm, 1, cob_id | PDO_INVALID), (mapping, 0, 0), (comm, 2, 1)]
        writes += [(mapping, i, e) for i, e in enumerate(entries, 1)]
        writes += [(mapping, 0, len(entries)), (comm, 1, cob_id)]
        fmt = {(comm, 1): "<I", (comm, 2): "<B", (mapping, 0): "<B"}
        for index, sub, value in writes:
            self._write(index, sub, fmt.get((index, sub), "<I"), value)
        for index, sub, value in writes[2:]:  # the end state of each (COB-ID valid)
            got = self._read(index, sub, fmt.get((index, sub), "<I"))
            if got & (0xFFFFFFFF if (index, sub) != (comm, 1) else 0x800007FF) != value:
                raise CanSetupError(
                    f"drive {self.cfg.node_id}: 0x{index:04X}:{sub:02X} read back as "
                    f"0x{got:x}, written 0x{value:x}: the PDO is not as configured; "
                    "refusing to enable")

    def _await_mode(self, mode: int) -> None:
        """0x6061 must follow 0x6060 (canopen's own mode setter only logs on a timeout)."""
        deadline = time.monotonic() + MODE_TIMEOUT_S
        shown = self._read(0x6061, 0, "<b")
        while shown != mode:
            if time.monotonic() > deadline:
                raise CanSetupError(f"drive {self.cfg.node_id}: 0x6061 (modes of operation "
                                    f"display) shows {shown}, not {mode} (cyclic synchronous "
                                    f"torque), {MODE_TIMEOUT_S * 1000:.0f} ms after 0x6060 "
                                    f"was set")
            time.sleep(0.01)
            shown = self._read(0x6061, 0, "<b")

    def _check_eds(self) -> None:
        """The EDS must describe every object the start-up and the PDOs use (PDO-mappable
        where mapped): a drive without them cannot run this rig, an EDS without them is
        another drive's."""
        if not len(self.od):
            return
        missing = [f"0x{i:04X} ({OBJECT_NAMES[i]})" for i in OBJECT_NAMES
                   if i not in self.od and i not in OPTIONAL_OBJECTS]
        if 0x1016 not in self.od:
            missing[0] += ": nothing would stop the drive if the host died"
        mapped = [e >> 16 for *_, entries in (RPDO1, TPDO1) for e in entries]
        missing += [f"0x{i:04X} (PDO-mappable)" for i in mapped
                    if i not in self.od or not self.od[i].pdo_mappable]
        if missing:
            raise CanSetupError(f"drive {self.cfg.node_id}: its EDS ({self.cfg.eds}) lacks "
                                f"{', '.join(missing)}, which this rig needs: a drive "
                                f"without them cannot run it (or the EDS is another drive's)")

    def _check_identity(self) -> None:
        """0x1018 vendor and product must be the EDS's (a wrong EDS, or a wrong drive)."""
        info = self.od.device_information
        want = {"vendor_id": info.vendor_number, "product_code": info.product_number}
        for key, value in want.items():
            if value is not None and self.identity.get(key, value) != value:
                raise CanSetupError(
                    f"drive {self.cfg.node_id}: 0x1018 reads {key.replace('_', ' ')} "
                    f"0x{self.identity[key]:08X}, its EDS ({self.cfg.eds}) says 0x{value:08X}: "
                    f"the wrong EDS in the rig file, or another drive at node {self.cfg.node_id}")

    def _identity(self) -> dict:
        """0x1018: vendor id, product code, revision, serial (for the session manifest and
        the commissioning record); CiA 301 makes all but the vendor id optional, so those an
        EDS leaves out (ZeroErr's eDriver has no serial) are not asked for."""
        fields = ("vendor_id", "product_code", "revision", "serial")
        ident = self.od.get(0x1018) if len(self.od) else None
        return {name: self._read(0x1018, i, "<I") for i, name in enumerate(fields, 1)
                if ident is None or i == 1 or i in ident}

    def _error_history(self) -> list[int] | None:
        """0x1003, the drive's error history, newest first (None: the drive has no 0x1003,
        which CiA 301 leaves optional)."""
        if len(self.od) and 0x1003 not in self.od:
            return None
        with self.receiving_sdo():
            try:
                n = struct.unpack("<B", self.node.sdo.upload(0x1003, 0)[:1])[0]
            except SdoError:
                return None
            return [self._read(0x1003, i, "<I") for i in range(1, n + 1)]

    @contextlib.contextmanager
    def receiving_sdo(self):
        """SDO transfers once the drive is up, between ticks: canopen's SDO client waits on its
        receive thread, which the loop replaced (see the module docstring), so one runs for the
        transfer. Keep it short: no host heartbeat goes out meanwhile (the drive's consumer
        time, 50 ms by default)."""
        if not self._reading:  # during connect canopen's own thread is running
            yield
            return
        receive = can.Notifier(self.bus, [*self.network.listeners, self], 0.01)
        self._reading = False
        try:
            yield
        finally:
            receive.stop(timeout=0.1)
            self._reading = True

    def _write(self, index: int, sub: int, fmt: str, value: int) -> None:
        try:
            self.node.sdo.download(index, sub, struct.pack(fmt, value))
        except SdoError as e:
            raise CanSetupError(self._sdo_failed("writing", index, sub, e)) from e

    def _read(self, index: int, sub: int, fmt: str) -> int:
        try:
            raw = self.node.sdo.upload(index, sub)
        except SdoError as e:
            raise CanSetupError(self._sdo_failed("reading", index, sub, e)) from e
        size = struct.calcsize(fmt)
        return struct.unpack(fmt, raw[:size].ljust(size, b"\0"))[0]

    def _sdo_failed(self, doing: str, index: int, sub: int, e: Exception) -> str:
        name = OBJECT_NAMES.get(index, "object")
        if index in self.od:  # the EDS's name, down to the sub-index
            obj = self.od[index]
            name = obj.name
            if not isinstance(obj, ODVariable):
                with contextlib.suppress(KeyError):
                    name = f"{obj.name}: {obj[sub].name}"
        return f"drive {self.cfg.node_id}: {doing} {name} (0x{index:04X}:{sub:02X}) failed: {e}"

    # ---- the rig interface ----------------------------------------------------------------
    def start_trial(self, coupled: bool, sprint: bool) -> None:
        """Coupled: shutdown -> switch on -> enable. UNCOUPLED: the drive stays disabled."""
        self.coupled, self.tau, self._imu_theta = coupled, 0.0, 0.0
        if self.simulation is not None:
            self.simulation.start_trial(coupled, sprint)
        if self.fault or not self._sensors_present(coupled):
            return
        steps = ((CW_SHUTDOWN, "ready to switch on"), (CW_SWITCH_ON, "switched on"),
                 (CW_ENABLE, "operation enabled"))
        for cw, state in steps if coupled else steps[:1]:
            if not self._reach(cw, state):
                return
        self.enabled = coupled

    def _sensors_present(self, coupled: bool) -> bool:
        """Before a trial (drive still off): every sensor it needs delivers frames at its rate
        for ``presence_ms``; otherwise a fault naming the missing ones (the trial refuses)."""
        c = self.cfg
        cycles = max(1, round(c.presence_ms / 1000.0 / self.dt))
        before = dict(self._counts)
        for _ in range(cycles):
            self._send_cyclic(CW_SHUTDOWN, 0)
            self._wait_reply()
        got = {k: self._counts[k] - before[k] for k in before}
        want = {"torque": cycles, "imu": cycles * self.dt * 1000.0 / c.imu_period_ms}
        needed = ("torque", "imu") if coupled else ("imu",)
        ids = {"torque": c.torque_frame_id, "imu": c.imu_frame_id}
        missing = [f"{k} (frame 0x{ids[k]:03x}: {got[k]} of ~{want[k]:.0f} in {c.presence_ms:.0f}"
                   f" ms)" for k in needed if got[k] < PRESENCE_SHARE * want[k]]
        if missing:
            self._set_fault("sensors missing before enabling: " + ", ".join(missing)
                            + "; check their power, cables and frame ids in the rig file")
        return not missing

    def _reach(self, controlword: int, state: str, timeout: float = STATE_TIMEOUT_S) -> bool:
        """Send ``controlword`` (zero torque) each cycle until the statusword shows ``state``;
        a timeout is a fault naming the state the drive is in instead."""
        deadline = time.monotonic() + timeout
        while self.fault is None:
            self._send_cyclic(controlword, 0)
            self._wait_reply()
            if cia402_state(self.statusword) == state:
                return True
            if time.monotonic() > deadline:
                self._set_fault(f"drive did not reach '{state}' within {timeout * 1000:.0f} ms "
                                f"(it shows '{cia402_state(self.statusword)}', statusword "
                                f"0x{self.statusword:04x})")
        return False

    def read(self) -> tuple[float, float, float, float]:
        if not self.coupled:  # the IMU on the ankle: angle by integrating its gyroscope
            self._imu_theta += self.dt * (self.gyro - self._imu_theta / 20.0)
            return self._imu_theta, 0.0, self.acc, self.gyro
        return self.theta, self.tau_s, self.acc, self.gyro

    def host_loss(self) -> dict:
        """Commissioning: the drive's own reaction to a lost host, measured (drive_watchdog)."""
        return drive_watchdog.host_loss(self)

    def keep_still(self) -> None:
        """A person is asked by the operator; can_sim's simulated subject here."""
        if self.simulation is not None:
            self.simulation.keep_still()

    def imu_linear(self) -> tuple[float, float]:
        """The two-axis IMU's newest sample (f_x, f_y), m/s²."""
        return self.axes

    def write(self, tau: float) -> None:
        self.tau = tau if self.enabled and self.fault is None else 0.0

    def show(self, e_x: float, cursor_speed: float, target_speed: float) -> None:
        """The subject display is the GUI's; a simulated subject (can_sim) is shown it here."""
        if self.simulation is not None:
            self.simulation.show(e_x, cursor_speed, target_speed)

    def advance(self) -> None:
        """This tick's transmit (RPDO, SYNC, host heartbeat) and the answer to the SYNC; then
        the drive's heartbeat judged, once every frame waiting has been read (after a stall of
        the host the drive's heartbeats and its EMCY are in the queue: judged before reading
        them, a host stall would read as the drive's silence; the fault's quick stop goes out
        the next tick, 1 ms later)."""
        # a fault: quick stop; UNCOUPLED or between trials: 'ready to switch on' (power off)
        cw = CW_QUICK_STOP if self.fault else (CW_ENABLE if self.enabled else CW_SHUTDOWN)
        per_mille = round(self.tau / self.cfg.rated_torque_Nm * 1000)
        self._send_cyclic(cw, max(-1000, min(1000, per_mille)))
        if self._wait_reply():
            self._lost = 0
        else:
            self._lost += 1
            if self._lost >= self.cfg.lost_tpdo_limit:
                self._set_fault(f"no TPDO from the drive for {self._lost} ticks")
        if self.bus.state == can.BusState.ERROR:
            self._set_fault("CAN bus-off")
        self._check_drive_heartbeat()

    def disable(self) -> None:
        """Quick stop and zero torque, now."""
        self.enabled, self.tau = False, 0.0
        self._send_cyclic(CW_QUICK_STOP, 0)  # a failed send is a fault; the drive's own
        # heartbeat consumer then stops it within its consumer time

    def idle(self) -> dict:
        """One bus cycle between trials: drive disabled, zero torque, RPDO + SYNC + host
        heartbeat, the drive's answer read and its heartbeat watched (see ``advance``)."""
        self.enabled, self.tau = False, 0.0
        if self.simulation is not None:  # can_sim: the simulated world waits between trials
            self.simulation.idle()
        self.advance()
        return {"theta": self.theta, "tau_s": self.tau_s, "acc": self.acc, "gyro": self.gyro,
                "drive": cia402_state(self.statusword), "statusword": self.statusword,
                "heartbeat_age_ms": (time.monotonic() - self._drive_hb) * 1000.0,
                "bus": self.bus.state.name}

    def reset_fault(self, timeout: float = 0.5) -> None:
        """CiA 402 fault reset (a rising edge of controlword bit 7), then wait for the fault
        bit to clear; ``fault`` stays set, with the statusword, if it does not."""
        if self.fault is None:
            return
        self.fault, self._lost, self._resetting = None, 0, True
        with self._owed_lock:  # a fresh start: answers lost before the fault are not owed
            self._owed = 0
        self._drive_hb = time.monotonic()  # a fresh window to hear the drive's heartbeat
        try:
            # NMT start: a lost host may have left it pre-operational or stopped (0x1029);
            # to a drive already operational it changes nothing (CiA 301)
            self.node.nmt.send_command(0x01)
            self.drive_nmt = None  # unknown until its next heartbeat
            self._send_cyclic(0x0000, 0)  # bit 7 low, then high: the rising edge
            self._wait_reply()
            deadline = time.monotonic() + timeout
            while time.monotonic() < deadline:
                self._send_cyclic(CW_FAULT_RESET, 0)
                fresh = self._wait_reply()  # this SYNC's statusword, not an older one
                if fresh and not self.statusword & SW_FAULT and self.fault is None:
                    return
        finally:
            self._resetting = False
        self._set_fault(f"drive still in fault after a fault reset "
                        f"(statusword 0x{self.statusword:04x})")

    @property
    def difficulty(self) -> bool:
        """A person reports difficulty through the operator's button; a simulated one here."""
        return self.simulation is not None and self.simulation.difficulty

    def close(self) -> None:
        self.disable()
        self.network.disconnect()


    # ---- helpers --------------------------------------------------------------------------
    def _send_cyclic(self, controlword: int, per_mille: int) -> None:
        c = self.cfg
        self._reply.clear()
        self._replied = False
        self._want_torque = self._torque_at == self._cycle
        with self._owed_lock:
            # that many owed: they are lost, not late. The loop has gone as many ticks without
            # a fresh angle and faults on the same tick (the lost-TPDO limit), so an old answer
            # arriving after this can never steer a running trial
            if self._owed >= c.lost_tpdo_limit:
                self._owed = 0
            self._owed += 1
            self._cycle += 1
        try:
            self.bus.send(can.Message(arbitration_id=0x200 + c.node_id, is_extended_id=False,
                                      data=struct.pack("<Hh", controlword, per_mille)))
            self.bus.send(self._sync_msg)
            self.bus.send(self._beat_msg)
        except can.CanError as e:  # e.g. transmit queue full
            self._set_fault(f"CAN transmit failed: {e}")

    def _wait_reply(self) -> bool:
        """Wait for this SYNC's answer; False when the drive's TPDO for it has not come."""
        if not self._reading:  # during connect: canopen's receive thread reads
            self._reply.wait(self.reply_timeout_s)
            return self._pos_at == self._cycle
        deadline = time.perf_counter() + self.reply_timeout_s
        while not self._replied:
            left = deadline - time.perf_counter()
            if left <= 0 or not self._receive(left):
                break
        while self._receive(0.0):  # whatever else has arrived (the IMU's frame, heartbeats)
            pass
        return self._pos_at == self._cycle

    def _receive(self, timeout: float) -> bool:
        """One frame from the bus, if one comes within ``timeout``: to this rig and to
        canopen (its node's heartbeat and EMCY consumers); False when none came."""
        try:
            msg = self.bus.recv(timeout)
        except (can.CanError, OSError) as e:  # e.g. the interface went down
            self._set_fault(f"CAN receive failed: {e}")
            return False
        if msg is None:
            return False
        self.on_message_received(msg)
        if (msg.arbitration_id in self.network.subscribers and not msg.is_error_frame
                and not msg.is_remote_frame):  # canopen's node: heartbeat, EMCY (as its own
            # receive listener passes them)
            self.network.notify(msg.arbitration_id, msg.data, msg.timestamp)
        return True

    def _check_drive_heartbeat(self) -> None:
        silent = time.monotonic() - self._drive_hb
        if silent > 3 * self.cfg.drive_heartbeat_ms / 1000.0:
            self._set_fault(f"drive heartbeat lost ({silent * 1000:.0f} ms)")


def interpolation_period(dt: float) -> tuple[int, int]:
    """0x60C2 for a period dt: (value, exponent) with dt = value · 10^exponent s (CiA 402)."""
    for exponent in (-3, -4, -5, -6):
        value = dt / 10.0**exponent
        if abs(value - round(value)) < 1e-6 and 1 <= round(value) <= 255:
            return round(value), exponent
    raise CanSetupError(f"control period {dt} s cannot be written to 0x60C2")


def frame_bits(data_bytes: int) -> int:
    """Bits on the wire of a standard (11-bit id) data frame, with worst-case bit stuffing:
    47 bits of frame overhead and 8 per data byte, one stuff bit per 4 of the 34 + 8n that
    can be stuffed (CAN 2.0A; the usual worst-case estimate)."""
    return 47 + 8 * data_bytes + (34 + 8 * data_bytes - 1) // 4


def bus_load(c: CanSettings, dt: float) -> dict:
    """The rig's estimated bus traffic: frames and bits per second and their share of the
    bit rate. Per period: RPDO1 (4 bytes), SYNC (0), host heartbeat (1), TPDO1 (8), the
    torque-sensor frame (2, +1 with a counter); the IMU frame (4, +1) at its own rate and the
    drive's heartbeat (1) at its producer time."""
    extra = 1 if c.sensor_counter else 0
    per_period = [4, 0, 1, 8, 2 + extra]
    rate = 1.0 / dt
    frames = len(per_period) * rate + 1000.0 / c.imu_period_ms + 1000.0 / c.drive_heartbeat_ms
    bits = (sum(frame_bits(n) for n in per_period) * rate
            + frame_bits(4 + extra) * 1000.0 / c.imu_period_ms
            + frame_bits(1) * 1000.0 / c.drive_heartbeat_ms)
    return {"frames_per_s": frames, "bits_per_s": bits, "share": bits / c.bitrate}


def can_sim_rig(settings: CanSettings, truth, subject, dt: float, seed: int,
                two_axis_imu: bool = False):
    """The CAN rig code against a simulated CiA 402 drive on an in-process link (can_link).

    A dry run of the whole CAN path (start-up, PDOs, SYNC, heartbeats) with nobody on the rig.
    The simulated drive is built from the rig file's EDS (by default the project's own drive),
    so a lab can dry-run its own drive's object dictionary; the host checks it against it.
    Returns (rig, simulated drive).
    """
    from ..sim.can_drive import SimulatedDrive
    from ..sim.can_link import link
    from ..sim.drive_eds import EDS_PATH
    from ..sim.rig import SimRig

    if not settings.eds:
        settings = settings.model_copy(update={"eds": str(EDS_PATH)})
    host, peer = link(f"exotrial-can-sim-{id(settings)}")
    sim = SimRig(truth, subject, dt, seed)
    drive_sim = SimulatedDrive(peer, sim, settings.node_id,
                               {"torque": settings.torque_frame_id, "imu": settings.imu_frame_id},
                               settings.rated_torque_Nm, settings.counts_per_rev,
                               counter=settings.sensor_counter, two_axis_imu=two_axis_imu,
                               eds=Path(settings.eds))  # the rig file's drive, simulated
    rig = CanRig(settings, dt, bus=host)
    rig.imu_two_axis = two_axis_imu
    rig.simulation = sim
    rig.connect()
    return rig, drive_sim
