"""A simulated CiA 402 servo drive (and the rig's CAN sensors) on a real python-can bus.

It is the CAN rig's test partner, refusing what real drives refuse. It is a canopen
``LocalNode`` with the object dictionary of its EDS (:mod:`exotrial.sim.drive_eds`, or another
drive's), whose SDO server answers with canopen's checks (unknown object 0x06020000, read-only
0x06010002, wrong length 0x06070010) and this drive's (a PDO mapping written while the PDO is
valid or its count non-zero 0x06010000, PDO parameters outside PRE-OPERATIONAL 0x08000022).
It sends TPDO1 on SYNC only for transmission types 1-240; lets 0x6061 follow 0x6060 only for
a mode 0x6502 lists; follows NMT (reset communication restores the communication objects'
defaults); consumes the host's heartbeat (and faults, torque off, EMCY 0x8130, when it stops);
produces its own heartbeat; runs the CiA 402 state machine in cyclic synchronous torque mode
(quick stop as 0x605A says); takes RPDO1 (controlword, target torque) and answers each SYNC
with TPDO1 (statusword, position, torque actual) plus the torque-sensor and IMU frames, with
the physics of :class:`~exotrial.sim.rig.SimRig` (the same plant and simulated subject)
advanced one period per SYNC. Faults can be injected: stop heartbeating, send an EMCY, raise
the statusword fault bit, go silent, drop TPDOs, answer one SYNC late, never follow 0x6060.
"""

from __future__ import annotations

import math
import struct
import threading
import time
from collections import deque
from pathlib import Path

import can
import canopen
from canopen.objectdictionary import import_od
from canopen.objectdictionary.datatypes import NUMBER_TYPES, VISIBLE_STRING
from canopen.sdo.exceptions import SdoAbortedError

from .drive_eds import EDS_PATH
from .rig import SimRig

SW_FAULT = 0x0008
#: 0x6502 bit of each mode of operation (CiA 402): PP, PV, TQ, HM, IP, CSP, CSV, CST
MODE_BITS = {1: 0, 3: 2, 4: 3, 6: 5, 7: 6, 8: 7, 9: 8, 10: 9}
PDO_OBJECTS = (0x1400, 0x1600, 0x1800, 0x1A00)
ABORT = {"access": 0x06010000, "state": 0x08000022,  # the refusals canopen does not make
         "not_mappable": 0x06040041, "too_long": 0x06040042}
#: the NMT state a heartbeat reports (CiA 301)
NMT_CODE = {"OPERATIONAL": 5, "STOPPED": 4, "PRE-OPERATIONAL": 127}
# statusword per CiA 402 state (low bits)
SW = {"switch_on_disabled": 0x0040, "ready": 0x0021, "switched_on": 0x0023,
      "enabled": 0x0027, "quick_stop": 0x0007, "fault": 0x0008}


def device_values(od) -> None:
    """Give a value to every object whose EDS leaves it to the device (no DefaultValue):
    a vendor's EDS describes a family of drives, so maxon's EPOS4 EDS, for one, has none for
    0x1018 or 0x6502. The identity comes from the EDS's [DeviceInfo] (serial 1); 0x6502 lists
    the one mode this drive runs, cyclic synchronous torque (bit 9); every other object reads
    0 (a number) or empty (a string or domain) until written."""
    info = od.device_information
    identity = {1: info.vendor_number, 2: info.product_number, 3: info.revision_number, 4: 1}
    for obj in od.values():
        variables = obj.values() if hasattr(obj, "values") else [obj]
        for var in variables:
            if var.value is not None or var.default is not None:
                continue
            if (var.index, var.subindex) == (0x6502, 0):
                var.default = 1 << MODE_BITS[10]
            elif var.index == 0x1018 and var.subindex in identity:
                var.default = identity[var.subindex] or 0
            elif var.data_type in NUMBER_TYPES:
                var.default = 0
            else:
                var.default = "" if var.data_type == VISIBLE_STRING else b""


class DriveValues:
    """The drive's object values as ``(index, sub) -> bytes``, held by its canopen LocalNode:
    what an SDO wrote, else the EDS's default. Reset communication forgets what was written
    to the communication objects (0x1000-0x1FFF): they are back at their EDS defaults."""

    def __init__(self, node: canopen.LocalNode):
        self.node = node
        # every SYNC reads ten objects (PDO validity and mapping, 0x1800's type); canopen's
        # lookup costs ~10 µs each, so values are kept until anything is written
        self._cache: dict[tuple[int, int], bytes] = {}
        self.version = 0  # counts the writes, for what the drive derives from the values
        set_data = node.set_data

        def stored(*args, **kwargs) -> None:  # an SDO download (after the drive's checks)
            try:
                set_data(*args, **kwargs)
            finally:
                self._written()

        node.set_data = stored

    def __getitem__(self, key: tuple[int, int]) -> bytes:
        value = self._cache.get(key)
        if value is None:
            value = self._cache[key] = self.node.get_data(*key)
        return value

    def __setitem__(self, key: tuple[int, int], value: bytes) -> None:
        self.node.data_store.setdefault(key[0], {})[key[1]] = bytes(value)
        self._written()

    def _written(self) -> None:
        self._cache.clear()
        self.version += 1

    def reset_communication(self) -> None:
        # the error history (0x1003) is kept, as drives keep it in non-volatile memory
        for index in [i for i in self.node.data_store if 0x1000 <= i < 0x2000 and i != 0x1003]:
            del self.node.data_store[index]
        self._written()


class _Replies:
    """What canopen's SDO server and NMT slave send through: the drive's own ``send`` (so
    an injected silence silences them too). Heartbeats come from the drive's own producer
    on its own clock, so canopen's periodic heartbeat task is not started."""

    def __init__(self, drive: SimulatedDrive):
        self.drive = drive

    def send_message(self, can_id: int, data, remote: bool = False) -> None:
        self.drive.send(can_id, bytes(data))

    def send_periodic(self, *args, **kwargs):
        return _NoTask()


class _NoTask:
    def stop(self) -> None:
        """Nothing runs."""


class SimulatedDrive(can.Listener):
    def __init__(self, bus: can.BusABC, rig: SimRig, node_id: int, sensor_ids: dict,
                 rated_torque_Nm: float, counts_per_rev: int, counter: bool = False,
                 two_axis_imu: bool = False,
                 eds: Path | None = None):
        self.bus, self.rig, self.id = bus, rig, node_id
        self.sensor_ids, self.rated, self.cpr = sensor_ids, rated_torque_Nm, counts_per_rev
        #: canopen's LocalNode holds the object dictionary loaded from the drive's EDS and
        #: serves SDO (expedited and segmented) with canopen's own checks: unknown object
        #: 0x06020000, read-only 0x06010002, wrong length 0x06070010; this drive's rules are
        #: a write callback (``_refuse_write``)
        self.node = canopen.LocalNode(node_id, import_od(str(eds or EDS_PATH), node_id))
        device_values(self.node.object_dictionary)
        self.node.sdo.network = self.node.nmt.network = _Replies(self)
        self.node.add_write_callback(self._on_write)
        self.node.add_read_callback(self._on_read)
        self.od = DriveValues(self.node)
        self._mapped_at: dict[int, tuple[int, bool]] = {}  # (od.version, valid and mapped)
        self.nmt = "PRE-OPERATIONAL"
        self.state = "switch_on_disabled"
        self.target = 0.0
        self.host_seen = None  # time of the last host heartbeat (bus time)
        self.t = 0.0
        self.emcy: list[int] = []
        self.fault_reaction: int | None = None  # the 0x605E option of the latest fault
        self.inject: set[str] = set()
        #: sensor frames: "stop" (none sent), "freeze" (the same bytes again, counter stuck) or
        #: "delay:N" (N frames late) from trial time ``at`` s: {"torque": ("stop", 0.5)}
        self.sensor_faults: dict[str, tuple[str, float]] = {}
        self.counter = counter
        self.two_axis_imu = two_axis_imu  # the IMU frame: two linear axes, gyro at byte 5
        self._n = {"torque": 0, "imu": 0}
        self._sent: dict[str, bytes] = {}
        self._history: dict[str, deque] = {}  # recent values, for "delay:N"
        self._syncs = 0
        self.lock = threading.Lock()
        self._alive = True
        #: seconds spent handling frames: on an in-process link the host's thread runs the
        #: drive, and a real drive's work is on its own processor (bench/worker.py)
        self.busy_s = 0.0
        self._held: list | None = None  # frames held back while the drive's transmit stalls
        # on python-can's bus the drive has its own receive thread; on an in-process link
        # (:mod:`exotrial.sim.can_link`) it takes each frame in the sender's thread
        self.notifier = None
        if hasattr(bus, "attach"):
            bus.attach(self.on_message_received)
        else:
            self.notifier = can.Notifier(bus, [self], timeout=0.01)
        self._watch = threading.Thread(target=self._consumer, daemon=True)
        self._watch.start()

    def _has(self, index: int) -> bool:
        """The drive has this object (a vendor's EDS may leave out what CiA 301 makes
        optional, the heartbeat objects included)."""
        return index in self.node.object_dictionary

    def _u(self, index: int, sub: int, fmt: str = "<I") -> int:
        raw = self.od[(index, sub)]
        size = struct.calcsize(fmt)
        return struct.unpack(fmt, raw[:size].ljust(size, b"\0"))[0]

    def _consumer(self) -> None:
        """Heartbeat consumer on the drive's own clock: the host silent -> fault, torque off.
        Also the heartbeat producer (0x1017): it beats whatever the host's SYNC rate.

        The thread sleeps until the next thing due (the next beat, or the moment the host's
        heartbeat would expire), at most 20 ms: waking every 2 ms instead took the GIL from
        the host's loop 500 times a second, a wake-up each (issue 12's compute budget)."""
        next_beat = time.monotonic()
        while self._alive:
            with self.lock:
                now = time.monotonic()
                hb_ms = self._u(0x1017, 0, "<H") if self._has(0x1017) else 0
                if hb_ms and now >= next_beat:
                    next_beat = now + hb_ms / 1000.0
                    if "no_heartbeat" not in self.inject:
                        self.send(0x700 + self.id, bytes([NMT_CODE[self.nmt]]))
                consumer = self._u(0x1016, 1) & 0xFFFF if self._has(0x1016) else 0  # ms
                wake = now + 0.02
                if consumer and self.host_seen is not None and self.state != "fault":
                    expires = self.host_seen + consumer / 1000.0
                    if now > expires:
                        self._connection_lost()
                    wake = min(wake, expires + 0.0005)
                if hb_ms:
                    wake = min(wake, next_beat)
            time.sleep(max(wake - time.monotonic(), 0.0005))

    # ---- bus ------------------------------------------------------------------------------
    def send(self, arb: int, data: bytes) -> None:
        if "silent" in self.inject:
            return
        if self._held is not None:
            self._held.append((arb, data))
            return
        self.bus.send(can.Message(arbitration_id=arb, data=data, is_extended_id=False))

    def on_message_received(self, msg: can.Message) -> None:
        t0 = time.perf_counter()
        try:
            with self.lock:
                self._take(msg)
        finally:  # on an in-process link this runs in the host's loop: its time is counted
            self.busy_s += time.perf_counter() - t0  # apart (the drive's, not the host's)

    def _take(self, msg: can.Message) -> None:
        a, d = msg.arbitration_id, bytes(msg.data)
        if a == 0x000 and len(d) >= 2 and d[1] in (0, self.id):
            self._nmt(d[0])
        elif a == 0x600 + self.id and self.nmt != "STOPPED":  # CiA 301: no SDO when stopped
            self.node.sdo.on_request(a, d, msg.timestamp)
        elif a == 0x200 + self.id and self.nmt == "OPERATIONAL" and self._mapped(0x1400):
            self._rpdo(d)
        elif a == 0x080 and self.nmt == "OPERATIONAL":
            self._sync()
        elif 0x701 <= a <= 0x77F and a != 0x700 + self.id:
            self.host_seen = time.monotonic()

    def _nmt(self, cmd: int) -> None:
        self.nmt = {0x01: "OPERATIONAL", 0x02: "STOPPED", 0x80: "PRE-OPERATIONAL",
                    0x81: "PRE-OPERATIONAL", 0x82: "PRE-OPERATIONAL"}.get(cmd, self.nmt)
        if cmd in (0x81, 0x82):
            self.state, self.target = "switch_on_disabled", 0.0
            self.od.reset_communication()
            self.host_seen = None
        self.send(0x700 + self.id, bytes([NMT_CODE[self.nmt]]))

    def _on_write(self, index: int, subindex: int, od, data: bytes) -> None:
        """canopen's write callback: refuse as real drives do (SdoAbortedError), and let
        0x6061 follow a mode written to 0x6060."""
        refused = self._refuse_write(index, subindex) or self._refuse_mapping(index, subindex,
                                                                             data)
        if refused:
            raise SdoAbortedError(ABORT[refused])
        if index == 0x6060:
            self._mode_requested(struct.unpack("<b", data[:1])[0])

    def _on_read(self, index: int, subindex: int, od) -> int | None:
        """canopen's read callback: 0x6041 read by SDO shows the state (as in the TPDO)."""
        if index == 0x6041:
            return self.statusword()
        return None

    def statusword(self) -> int:
        return SW[self.state] | (SW_FAULT if "fault_bit" in self.inject else 0)

    def _refuse_write(self, index: int, sub: int) -> str:
        """Why this drive refuses a write canopen's own checks let through ("" if none)."""
        if index in PDO_OBJECTS:
            if self.nmt != "PRE-OPERATIONAL":
                return "state"
            if index in (0x1600, 0x1A00):
                valid = not self._u(index - 0x200, 1) & 0x80000000
                if (sub == 0 and valid) or (sub > 0 and self._u(index, 0, "<B")):
                    return "access"
        return ""

    def _refuse_mapping(self, index: int, sub: int, data: bytes) -> str:
        """A mapping entry must name an object the EDS lets be mapped (0x06040041), the
        count must keep the PDO within 64 bits (0x06040042), as CiA 301 drives check."""
        if index not in (0x1600, 0x1A00) or len(data) < 1:
            return ""
        od = self.node.object_dictionary
        if sub > 0:
            entry = int.from_bytes(data[:4], "little")
            target = entry >> 16, entry >> 8 & 0xFF
            var = od.get_variable(*target)
            if var is None or not var.pdo_mappable:
                return "not_mappable"
            return ""
        n = min(data[0], len(od[index]) - 1)  # more than it has: canopen's range check
        bits = sum(self._u(index, i) & 0xFF for i in range(1, n + 1))
        return "too_long" if bits > 64 else ""

    def _mode_requested(self, mode: int) -> None:
        """0x6061 follows 0x6060 for a mode 0x6502 lists (unless injected: never)."""
        bit = MODE_BITS.get(mode)
        if (bit is not None and self._u(0x6502, 0) >> bit & 1
                and "mode_stuck" not in self.inject):
            self.od[(0x6061, 0)] = struct.pack("<b", mode)

    def _rpdo(self, d: bytes) -> None:
        control, torque = struct.unpack_from("<Hh", d)
        self.target = torque * self.rated / 1000.0
        if self.state == "fault":
            if control & 0x80:  # fault reset
                self.state = "switch_on_disabled"
            return
        if control & 0x02 == 0:  # disable voltage
            self.state = "switch_on_disabled"
        elif control & 0x06 == 0x02:  # quick stop
            self._quick_stop()
        elif control & 0x07 == 0x06:  # shutdown (transitions 2, 6, 8)
            self.state = "ready"
        elif control & 0x0F == 0x07 and self.state in ("ready", "enabled"):  # 3, 5
            self.state = "switched_on"
        elif control & 0x0F == 0x0F and self.state in ("ready", "switched_on", "quick_stop"):
            self.state = "enabled"  # 4 (3 + 4 from ready to switch on), 16
        # anything else is no transition (CiA 402): e.g. 'enable operation' while switch on
        # disabled leaves the drive off, however long the host sends it

    def _connection_lost(self) -> None:
        """The host's heartbeat expired: EMCY 0x8130 (CiA 301), then what 0x6007 says (CiA
        402): 1 fault, 2 disable voltage, 3 quick stop (as 0x605A says), 0 nothing at all.
        A drive without 0x6007 does what its maker chose; this one, as CiA 402 drives
        typically do, faults (the 0x605E reaction, then fault). Then 0x1029:01, where the
        drive has it: the NMT state a communication error leads to (CiA 301)."""
        option = self._u(0x6007, 0, "<h") if self._has(0x6007) else 1
        if option == 1:
            self._fault(0x8130)
        else:
            self.log_error(0x8130)
            self.host_seen = None  # reported once; the consumer restarts with the next beat
            self.send(0x080 + self.id, struct.pack("<HB5x", 0x8130, 0x11))
            if option == 2:
                self.state, self.target = "switch_on_disabled", 0.0
            elif option == 3:
                self._quick_stop()
        self._communication_error()

    def _communication_error(self) -> None:
        """0x1029:01 (CiA 301): 0 to pre-operational (from operational), 1 no change, 2 to
        stopped; either of the first and the last ends the PDOs."""
        if not self._has(0x1029):
            return
        behaviour = self._u(0x1029, 1, "<B")
        if behaviour == 0 and self.nmt == "OPERATIONAL":
            self.nmt = "PRE-OPERATIONAL"
        elif behaviour == 2:
            self.nmt = "STOPPED"

    def _quick_stop(self) -> None:
        """Quick stop (the ramp is instant here); 0x605A 5-8: stay in quick stop active;
        0-4: on to switch on disabled (motor unpowered); without 0x605A: 2, CiA 402's
        default."""
        option = self._u(0x605A, 0, "<h") if self._has(0x605A) else 2  # CiA 402's default
        stay = option in (5, 6, 7, 8)
        self.state = ("quick_stop" if stay and self.state in ("enabled", "quick_stop")
                      else "switch_on_disabled")
        self.target = 0.0

    def _fault(self, code: int) -> None:
        """Fault reaction, then fault (CiA 402): the reaction 0x605E names (0 disable drive
        function, the motor free; 1-4 a ramp first, instant here) ends with no torque either
        way; ``fault_reaction`` keeps which was taken, as the drive's own record."""
        self.fault_reaction = self._u(0x605E, 0, "<h") if self._has(0x605E) else None
        self.state, self.target = "fault", 0.0
        self.log_error(code)
        self.send(0x080 + self.id, struct.pack("<HB5x", code, 0x01))

    def log_error(self, code: int) -> None:
        """Into the error history 0x1003, newest first (CiA 301), at most 4 kept."""
        n = self._u(0x1003, 0, "<B")
        for i in range(min(n, 3), 0, -1):
            self.od[0x1003, i + 1] = self.od[0x1003, i]
        self.od[0x1003, 1] = struct.pack("<I", code)
        self.od[0x1003, 0] = bytes([min(n + 1, 4)])

    def _sync(self) -> None:
        dt = self.rig.dt
        self.t += dt
        if "emcy" in self.inject:
            self.inject.discard("emcy")
            self._fault(0x2310)  # over-current
        enabled = self.state == "enabled"
        self.rig.enabled = enabled
        self.rig.write(self.target if enabled else 0.0)
        self.rig.advance()
        theta, tau_s, acc, gyro = self.rig.read()
        sw = self.statusword()
        if "late_tpdo" in self.inject:  # once: this SYNC's answer comes 5 ms late
            self.inject.discard("late_tpdo")
            self._stall_transmit(0.005)
        if "drop_tpdo" not in self.inject and self._tpdo_due():
            pos = round(theta / (2 * math.pi) * self.cpr)
            self.send(0x180 + self.id, struct.pack("<Hih", sw, pos,
                                                   round(self.target * 1000 / self.rated)))
        self._sensor("torque", struct.pack("<h", _clip16(tau_s * 100)))
        self._syncs += 1
        # the IMU's frame goes out when the simulated IMU takes a new sample (200 Hz): sent on
        # another phase, its value reached the host up to 4 ms late, a lag in the compensator
        # path that the sim rig does not have. Between trials the world waits: own clock.
        k = self._syncs if self.rig.waiting else self.rig._k
        if k % self.rig.imu_every == 0 and self.two_axis_imu:
            f_x, f_y = self.rig.imu_linear()
            self._sensor("imu", struct.pack("<hh", _clip16(f_x / AXIS_LSB),
                                            _clip16(f_y / AXIS_LSB)),
                         tail=struct.pack("<h", _clip16(gyro * 1000)))
        elif k % self.rig.imu_every == 0:
            self._sensor("imu", struct.pack("<hh", _clip16(acc * 100), _clip16(gyro * 1000)))

    def _tpdo_due(self) -> bool:
        """TPDO1 goes out on this SYNC only if valid, mapped as this drive sends it, and
        synchronous (transmission types 1-240: every n-th SYNC)."""
        kind = self._u(0x1800, 2, "<B")
        return self._mapped(0x1800) and 1 <= kind <= 240 and self._syncs % kind == 0

    def _mapped(self, comm: int) -> bool:
        """The PDO is valid and mapped with the entries this drive packs (RPDO1: controlword,
        target torque; TPDO1: statusword, position, torque)."""
        known = self._mapped_at.get(comm)
        if known is not None and known[0] == self.od.version:
            return known[1]
        entries = {0x1400: (0x60400010, 0x60710010),
                   0x1800: (0x60410010, 0x60640020, 0x60770010)}[comm]
        mapping = comm + 0x200
        ok = (not self._u(comm, 1) & 0x80000000 and self._u(mapping, 0, "<B") == len(entries)
              and all(self._u(mapping, i) == e for i, e in enumerate(entries, 1)))
        self._mapped_at[comm] = (self.od.version, ok)
        return ok

    def _sensor(self, name: str, payload: bytes, tail: bytes | None = None) -> None:
        """One sensor frame (with its rolling counter if the rig has them), or the injected
        fault: nothing ("stop"), the previous frame again ("freeze"), or the value of N frames
        ago ("delay:N": frames at their rate, counters in order, old values: a sensor whose
        data lag, which no freshness test can see)."""
        kind, at = self.sensor_faults.get(name, ("", math.inf))
        faulty = self.rig._k * self.rig.dt >= at
        if faulty and kind in ("stop", "freeze"):
            if kind == "stop" or name not in self._sent:
                return
            self.send(self.sensor_ids[name], self._sent[name])
            return
        if kind.startswith("delay:"):  # recent values kept only for a delay injected
            history = self._history.setdefault(name, deque(maxlen=256))
            history.append(payload)
            if faulty:
                payload = history[max(0, len(history) - 1 - int(kind.split(":")[1]))]
        if self.counter:
            payload += bytes([self._n[name] % 256])
            self._n[name] += 1
        elif tail is not None:  # the counter's byte, unused
            payload += b"\0"
        if tail is not None:
            payload += tail
        self._sent[name] = payload
        self.send(self.sensor_ids[name], payload)

    def _stall_transmit(self, seconds: float) -> None:
        """The drive's transmit stalls: this and later frames go out, in order, ``seconds``
        later (as a busy drive's would; CAN frames from one node never overtake each other)."""
        self._held = []

        def release() -> None:
            with self.lock:
                held, self._held = self._held, None
                for arb, data in held:
                    self.send(arb, data)

        threading.Timer(seconds, release).start()

    def shutdown(self) -> None:
        """Stop the drive (its receive thread and heartbeat consumer)."""
        self._alive = False
        if self.notifier is not None:
            self.notifier.stop()
        else:
            self.bus.shutdown()


AXIS_LSB = 0.002  # m/s² per count of the two-axis IMU's frame (±65 m/s²)


def _clip16(x: float) -> int:
    return max(-32768, min(32767, round(x)))
