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
with TPDO1 (statusword, position, torque actual), TPDO2 as the host mapped it (an analog
input's live value) and the rig's sensors as the rig file describes them (sim/sensor_outputs.py:
DBC frames, drive objects, CANopen sensor nodes, a serial MTi), with the physics of
:class:`~exotrial.sim.rig.SimRig` (the same plant and simulated subject) advanced one period
per SYNC. Faults can be injected: stop heartbeating, send an EMCY, raise
the statusword fault bit, go silent, drop TPDOs, answer one SYNC late, never follow 0x6060.
"""

from __future__ import annotations

import math
import struct
import threading
import time
from pathlib import Path

import can
import canopen
from canopen.objectdictionary import import_od
from canopen.sdo.exceptions import SdoAbortedError

from ..bus.can_settings import RPDO1, TPDO1
from ..bus.cia402 import MODE_BITS, STATUSWORD, SW_FAULT, transition
from .can_link import DeviceEnd
from .canopen_slave import (  # noqa: F401 - device_values, DriveValues re-exported
    ABORT,
    NMT_CODE,
    NMT_COMMAND,
    DriveValues,
    PdoRules,
    _Replies,
    device_values,
)
from .drive_eds import EDS_PATH
from .rig import SimRig
from .sensor_outputs import SensorOutputs, frame


class SimulatedDrive(PdoRules, can.Listener):
    def __init__(self, bus: can.BusABC | DeviceEnd, rig: SimRig, node_id: int,
                 rated_torque_Nm: float, counts_per_rev: int, outputs: SensorOutputs,
                 eds: Path | None = None):
        self.bus, self.rig, self.id = bus, rig, node_id
        self.rated, self.cpr = rated_torque_Nm, counts_per_rev
        #: the rig's sensors as the rig file describes them (sim/sensor_outputs.py)
        self.outputs = outputs
        #: the live values of inputs mapped into TPDO2 (an analog input), by (index, sub)
        self.inputs: dict[tuple[int, int], bytes] = {}
        #: canopen's LocalNode holds the object dictionary loaded from the drive's EDS and
        #: serves SDO (expedited and segmented) with canopen's own checks: unknown object
        #: 0x06020000, read-only 0x06010002, wrong length 0x06070010; this drive's rules are
        #: a write callback (``_refuse_write``)
        self.node = canopen.LocalNode(node_id, import_od(str(eds or EDS_PATH), node_id))
        device_values(self.node.object_dictionary)
        # replies go out through the drive's own bus, not a canopen Network
        self.node.sdo.network = self.node.nmt.network = _Replies(self)  # type: ignore[assignment]
        self.node.add_write_callback(self._on_write)
        self.node.add_read_callback(self._on_read)
        self.od = DriveValues(self.node)
        self._mapped_at: dict[int, tuple[int, bool]] = {}  # (od.version, valid and mapped)
        self.nmt = "PRE-OPERATIONAL"
        self.state = "switch on disabled"
        self.target = 0.0
        self.host_seen: float | None = None  # time of the last host heartbeat (bus time)
        self.guard_seen: float | None = None  # node guarding: the last guard request
        self._toggle = 0  # the toggle bit of the next guard answer (CiA 301)
        self.t = 0.0
        self.emcy: list[int] = []
        self.fault_reaction: int | None = None  # the 0x605E option of the latest fault
        self.inject: set[str] = set()
        self.two_axis_imu = "acc_t" in outputs.plan.channels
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

    @property
    def sensor_faults(self) -> dict[str, tuple[str, float]]:
        """Sensor faults from trial time ``at`` s, e.g. {"torque": ("stop", 0.5)}: "stop",
        "freeze", "delay:N", "counter", "invalid" (sim/sensor_outputs.py)."""
        return self.outputs.faults

    @sensor_faults.setter
    def sensor_faults(self, faults: dict) -> None:
        self.outputs.faults.clear()
        self.outputs.faults.update(faults)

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
                life = self._life_time_ms()
                if life and self.guard_seen is not None and self.state != "fault":
                    expires = self.guard_seen + life / 1000.0
                    if now > expires:
                        self.guard_seen = None  # reported once; restarts with a request
                        self._connection_lost()
                    wake = min(wake, expires + 0.0005)
                if hb_ms:
                    wake = min(wake, next_beat)
            time.sleep(max(wake - time.monotonic(), 0.0005))

    # ---- bus ------------------------------------------------------------------------------
    def send(self, arb: int, data: bytes) -> None:
        self.send_frame(arb, data)

    def send_frame(self, key: int, data: bytes) -> None:
        """A frame (key: its id, | EXTENDED for a 29-bit one), unless the drive is silent;
        held back, in order, while its transmit stalls."""
        if "silent" in self.inject:
            return
        if self._held is not None:
            self._held.append((key, data))
            return
        self.bus.send(frame(key, data))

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
        elif a == 0x700 + self.id and msg.is_remote_frame:
            self._guard_request()
        elif 0x701 <= a <= 0x77F and a != 0x700 + self.id:
            self.host_seen = time.monotonic()

    def _life_time_ms(self) -> int:
        """Node guarding's life time, guard time (0x100C) × life time factor (0x100D); 0
        when the drive has none, or while its heartbeat is on (CiA 301 then guards not)."""
        if not (self._has(0x100C) and self._has(0x100D)):
            return 0
        if self._has(0x1017) and self._u(0x1017, 0, "<H"):
            return 0
        return self._u(0x100C, 0, "<H") * self._u(0x100D, 0, "<B")

    def _guard_request(self) -> None:
        """Node guarding (CiA 301): the answer is the NMT state with a toggle bit that
        alternates; the request starts (or feeds) life guarding. A drive whose heartbeat is on
        does not guard (and answers no request). Injected "no_guard": the answers are lost."""
        if not self._life_time_ms():
            return
        self.guard_seen = time.monotonic()
        if "no_guard" not in self.inject:
            self.send(0x700 + self.id, bytes([self._toggle | NMT_CODE[self.nmt]]))
        self._toggle ^= 0x80

    def _nmt(self, cmd: int) -> None:
        self.nmt = NMT_COMMAND.get(cmd, self.nmt)
        if cmd in (0x81, 0x82):
            self.state, self.target = "switch on disabled", 0.0
            self.od.reset_communication()
            self.host_seen = self.guard_seen = None
            self._toggle = 0
        if cmd in (0x81, 0x82) or not self._life_time_ms():  # a guarded node speaks on
            self.send(0x700 + self.id, bytes([NMT_CODE[self.nmt]]))  # 0x700 only when asked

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
        return STATUSWORD[self.state] | (SW_FAULT if "fault_bit" in self.inject else 0)

    def _mode_requested(self, mode: int) -> None:
        """0x6061 follows 0x6060 for a mode 0x6502 lists (unless injected: never)."""
        bit = MODE_BITS.get(mode)
        if (bit is not None and self._u(0x6502, 0) >> bit & 1
                and "mode_stuck" not in self.inject):
            self.od[(0x6061, 0)] = struct.pack("<b", mode)

    def _rpdo(self, d: bytes) -> None:
        control, torque = struct.unpack_from("<Hh", d)
        self.target = torque * self.rated / 1000.0
        new = transition(self.state, control)  # the CiA 402 state machine (device/cia402.py)
        if new == "quick stop active":
            self._quick_stop()
        else:
            self.state = new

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
                self.state, self.target = "switch on disabled", 0.0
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
        self.state = ("quick stop active" if stay and self.state in ("operation enabled",
                                                                   "quick stop active")
                      else "switch on disabled")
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
        enabled = self.state == "operation enabled"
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
        # the IMU's samples go out when the simulated IMU takes one (200 Hz): sent on another
        # phase, its value reached the host up to 4 ms late, a lag in the compensator path
        # that the sim rig does not have. Between trials the world waits: its own clock.
        k = self._syncs if self.rig.waiting else self.rig.k
        imu_sample = k % self.rig.imu_every == 0
        readings = {"torque": tau_s, "gyro": gyro, "acc": acc}
        if self.two_axis_imu and imu_sample:
            readings["acc_t"], readings["acc_r"] = self.rig.imu_linear()
        t = self.rig.k * dt
        self.outputs.emit(readings, imu_sample, t, self)
        out = self.outputs
        if (out.plan.tpdo2 and "drop_tpdo" not in self.inject
                and not out.pdo_stopped(out.plan.tpdo2, t) and self.tpdo_valid(0x1801,
                                                                               self._syncs)):
            self.send(0x280 + self.id, self.tpdo_payload(0x1801, self.inputs))
        self._syncs += 1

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
        entries = {RPDO1[0]: RPDO1[3], TPDO1[0]: TPDO1[3]}[comm]  # the layout it packs
        mapping = comm + 0x200
        ok = (not self._u(comm, 1) & 0x80000000 and self._u(mapping, 0, "<B") == len(entries)
              and all(self._u(mapping, i) == e for i, e in enumerate(entries, 1)))
        self._mapped_at[comm] = (self.od.version, ok)
        return ok

    def _stall_transmit(self, seconds: float) -> None:
        """The drive's transmit stalls: this and later frames go out, in order, ``seconds``
        later (as a busy drive's would; CAN frames from one node never overtake each other)."""
        self._held = []

        def release() -> None:
            with self.lock:
                held, self._held = self._held or [], None
                for key, data in held:
                    self.send_frame(key, data)

        threading.Timer(seconds, release).start()

    def shutdown(self) -> None:
        """Stop the drive (its receive thread and heartbeat consumer) and its sensors."""
        self._alive = False
        for node in self.outputs.nodes.values():
            node.shutdown()
        for mti in self.outputs.mtis.values():
            mti.shutdown()
        if self.notifier is not None:
            self.notifier.stop()
        else:
            self.bus.shutdown()

