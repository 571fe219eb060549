"""Bringing the drive (and any CANopen sensor node) up over SDO, as its EDS describes it.

The order CiA 301/402 drives require: the bus load estimated (refused above 70 %); NMT reset
communication (pre-operational); the drive's identity (0x1018) read and matched with its EDS;
0x6502 must list cyclic synchronous torque; by SDO the heartbeat producer time, then the drive's
reaction to a lost host (drive_watchdog.py: the consumer time for the host, or on a drive without
a heartbeat consumer node guarding with its heartbeat off; and 0x6007 or, on a drive without
it, its 0x605E fault reaction; 0x605A and 0x1029:01 where present; each read back), the
interpolation period (the control period); each PDO configured as CiA 301 says (COB-ID
invalidated, mapping count 0, transmission type 1 = every SYNC, entries, count, COB-ID
valid again) and read back: RPDO1, TPDO1 and, when the sensor plan reads drive objects, TPDO2;
0x6060 = 10 and 0x6061 polled until it shows 10; **refuse to enable** unless all is as written;
each CANopen sensor node configured the same way (identity, heartbeat producer, its TPDO1 on
every SYNC), then NMT start for all and their heartbeats awaited. Every SDO abort is reported
with the object's name (the EDS's), its index and the abort code's meaning.
"""

from __future__ import annotations

import contextlib
import struct
import time

import can
import canopen
from canopen.objectdictionary import ODVariable
from canopen.sdo.exceptions import SdoError

from ..bus.can_settings import (
    MAX_BUS_LOAD,
    MODE_TIMEOUT_S,
    OBJECT_NAMES,
    OPTIONAL_OBJECTS,
    PDO_INVALID,
    RPDO1,
    TPDO1,
    TPDO2,
    CanSetupError,
    bus_load,
    interpolation_period,
)
from ..bus.cia402 import CST_MODE, CST_SUPPORTED, CW_SHUTDOWN
from . import drive_watchdog
from .can_parts import CanParts


class CanStartup(CanParts):
    """The start-up half of :class:`~exotrial.device.can_rig.CanRig` (its SDO side)."""

    def connect(self, timeout: float = 2.0) -> None:
        """Bring the drive up (see the module docstring); CanSetupError says what failed."""
        c = self.cfg
        imu_period = 1.0 / self.imu_rate_hz
        guarded = drive_watchdog.life_guarded(self.od)
        self.bus_load = bus_load(c, self.dt, self.plan.frames(self.dt, imu_period), guarded)
        if self.bus_load["share"] > MAX_BUS_LOAD:
            raise CanSetupError(f"bus load {self.bus_load['share']:.0%} at {c.bitrate} bit/s "
                                f"(over {MAX_BUS_LOAD:.0%}): raise the bit rate or the period")
        self._check_eds()
        self.node.nmt.send_command(0x82)  # reset communication -> pre-operational
        self._guard_toggle = None  # a guarded drive's first answer after it has toggle 0
        for n in self.sensor_nodes.values():
            n.nmt.send_command(0x82)
        time.sleep(0.01)
        self.identity = self._identity(self.node, self.od)
        self._check_identity(self.node, self.od, self.identity)
        self.error_history = self.read_error_history()
        supported = self.sdo_upload(0x6502, 0, "<I")
        if not supported & CST_SUPPORTED:
            raise CanSetupError(f"drive {c.node_id}: 0x6502 (supported drive modes) reads "
                                f"0x{supported:08x}, without cyclic synchronous torque (bit 9)")
        self._configure_watchdog(guarded)
        value, exponent = interpolation_period(self.dt)
        self.sdo_download(0x60C2, 1, "<B", value)
        self.sdo_download(0x60C2, 2, "<b", exponent)
        for comm, mapping, base, entries in (RPDO1, TPDO1):
            self._configure_pdo(comm, mapping, base + c.node_id, entries)
        if self.plan.tpdo2:  # the drive objects the sensors name (an analog input ...)
            comm, mapping, base = TPDO2
            self._configure_pdo(comm, mapping, base + c.node_id,
                                tuple(o.entry for o in self.plan.tpdo2))
        self.sdo_download(0x6060, 0, "<b", CST_MODE)
        self._await_mode(CST_MODE)
        self._watchdog_still_set(guarded)
        for nid in self.sensor_nodes:
            self._sensor_node_up(nid)
        self._open_serial()
        self.node.nmt.send_command(0x01)  # start
        for n in self.sensor_nodes.values():
            n.nmt.send_command(0x01)
        self._await_heartbeats(timeout)
        # from here the loop reads the bus itself (see the module docstring)
        assert self.network.notifier is not None  # connect() started it
        self.network.notifier.stop(timeout=0.1)
        self._reading = True
        self._send_cyclic(CW_SHUTDOWN, 0)
        self._wait_reply()

    def _configure_watchdog(self, guarded: bool) -> None:
        """The drive's heartbeat (off where it is guarded), 0x1016 or guarding, and its
        reaction to a lost host, written and read back (drive_watchdog)."""
        c = self.cfg
        if not guarded:
            self.sdo_download(0x1017, 0, "<H", c.drive_heartbeat_ms)
        elif 0x1017 in self.od:  # CiA 301: a node guards only with its heartbeat off
            self.sdo_download(0x1017, 0, "<H", 0)
        try:
            self.watchdog = drive_watchdog.configure(self)
        except drive_watchdog.WatchdogRefused as e:
            raise CanSetupError(str(e)) from None
        self.guard_s = c.guard_time_ms / 1000.0 if guarded else 0.0

    def _watchdog_still_set(self, guarded: bool) -> None:
        """Again, after the PDOs: the drive still guarded, or consuming the host's heartbeat,
        as configured; CanSetupError otherwise."""
        c = self.cfg
        if guarded:
            got = (self.sdo_upload(0x100C, 0, "<H"), self.sdo_upload(0x100D, 0, "<B"))
            want = (c.guard_time_ms, drive_watchdog.life_time_factor(c))
            if got != want:
                raise CanSetupError(f"drive {c.node_id}: guard time and life time factor "
                                    f"read back as {got}, written {want}; refusing to enable "
                                    "without them")
            return
        consumer = self.sdo_upload(0x1016, 1, "<I")
        if consumer & 0xFFFF != c.host_heartbeat_timeout_ms or consumer >> 16 != c.host_id:
            raise CanSetupError(f"drive {c.node_id}: heartbeat consumer read back as "
                                f"0x{consumer:08x}; refusing to enable without it")

    def _await_heartbeats(self, timeout: float) -> None:
        """After NMT start: the drive's heartbeat, and every sensor node's."""
        c = self.cfg
        self._drive_hb = 0.0
        for nid in self.sensor_nodes:
            self._node_hb[nid] = 0.0
        deadline = time.monotonic() + timeout
        while self._drive_hb == 0.0 or 0.0 in self._node_hb.values():
            self._send_cyclic(CW_SHUTDOWN, 0)  # keep our heartbeat going meanwhile
            if time.monotonic() > deadline:
                silent = [f"drive {c.node_id}" + (" (no answer to its guard requests)"
                                                  if self.guard_s else "")
                          ] if self._drive_hb == 0.0 else []
                silent += [f"sensor node {n}" for n, t in self._node_hb.items() if t == 0.0]
                raise CanSetupError(f"{', '.join(silent)}: no heartbeat after NMT start")
            time.sleep(0.005)

    def _sensor_node_up(self, nid: int) -> None:
        """A CANopen sensor node: identity as its EDS says, heartbeat producer, its TPDO1
        carrying the plan's objects on every SYNC (read back)."""
        plan = self.plan.nodes[nid]
        node = self.sensor_nodes[nid]
        ident = self._identity(node, plan.od)
        self._check_identity(node, plan.od, ident)
        self.sensor_identity[nid] = ident
        self.sdo_download(0x1017, 0, "<H", plan.heartbeat_ms, node)
        self._configure_pdo(0x1800, 0x1A00, 0x180 + nid, tuple(o.entry for o in plan.objects),
                            node)

    def _open_serial(self) -> None:
        """The serial IMUs' ports, each read by its own thread (serial_feed.SerialFeed)."""
        from .sensors.serial_feed import SerialFeed

        for port, plan in self.plan.serial.items():
            try:
                feed = SerialFeed(plan, self.hub, self.serial_ports.get(port))
            except OSError as e:
                raise CanSetupError(str(e)) from None
            self.hub.serial.append(feed)

    def _configure_pdo(self, comm: int, mapping: int, cob_id: int, entries: tuple,
                       node: canopen.RemoteNode | None = None) -> None:
        """CiA 301 order: invalidate, count 0, transmission type 1 (every SYNC), entries, count,
        validate; then every value read back. By explicit sub-index: canopen's PdoMap.save()
        (2.4) writes no entry at all into a mapping object of type ARRAY (ZeroErr's eDriver
        EDS), as its SDO array's length is read from the drive after it has set it to 0. A
        mapping the EDS makes read-only (a simple sensor's fixed TPDO) is used as it is when it
        carries exactly ``entries``, in order."""
        fmt = {(comm, 1): "<I", (comm, 2): "<B", (mapping, 0): "<B"}
        if self._fixed(mapping, node):
            self._check_fixed(comm, mapping, cob_id, entries, node)
            return
        writes = [(comm, 1, cob_id | PDO_INVALID), (mapping, 0, 0), (comm, 2, 1)]
        writes += [(mapping, i, e) for i, e in enumerate(entries, 1)]
        writes += [(mapping, 0, len(entries)), (comm, 1, cob_id)]
        for index, sub, value in writes:
            self.sdo_download(index, sub, fmt.get((index, sub), "<I"), value, node)
        for index, sub, value in writes[2:]:  # the end state of each (COB-ID valid)
            got = self.sdo_upload(index, sub, fmt.get((index, sub), "<I"), node)
            if got & (0xFFFFFFFF if (index, sub) != (comm, 1) else 0x800007FF) != value:
                raise CanSetupError(
                    f"{self._who(node)}: 0x{index:04X}:{sub:02X} read back as "
                    f"0x{got:x}, written 0x{value:x}: the PDO is not as configured; "
                    "refusing to enable")

    def _fixed(self, mapping: int, node: canopen.RemoteNode | None) -> bool:
        """The EDS says this PDO's mapping cannot be written (its count is ro or const)."""
        od = node.object_dictionary if node is not None else self.od
        if mapping not in od:
            return False
        count = od.get_variable(mapping, 0)
        return count is not None and not count.writable

    def _check_fixed(self, comm: int, mapping: int, cob_id: int, entries: tuple,
                     node: canopen.RemoteNode | None) -> None:
        """A fixed mapping must carry ``entries`` in order, on its COB-ID, on every SYNC
        (the transmission type set to 1 where it can be, else already 1)."""
        who, name = self._who(node), OBJECT_NAMES.get(mapping, f"0x{mapping:04X}")
        got = [self.sdo_upload(mapping, i, "<I", node)
               for i in range(1, self.sdo_upload(mapping, 0, "<B", node) + 1)]
        if tuple(got) != tuple(entries):
            listed = ", ".join(f"0x{e >> 16:04X}:{e >> 8 & 0xFF:02X}" for e in got) or "nothing"
            want = ", ".join(f"0x{e >> 16:04X}:{e >> 8 & 0xFF:02X}" for e in entries)
            raise CanSetupError(f"{who}: its {name} (0x{mapping:04X}) is fixed (read-only in its "
                                f"EDS) and carries {listed}; the rig file asks for {want}: name "
                                "the objects it carries, in that order")
        od = node.object_dictionary if node is not None else self.od
        kind, ident = ((od.get_variable(comm, 2), od.get_variable(comm, 1)) if comm in od
                       else (None, None))
        if kind is None or kind.writable:  # CiA 301: the PDO invalid while it changes
            writes = [(1, cob_id | PDO_INVALID), (2, 1), (1, cob_id)] if (
                ident is None or ident.writable) else [(2, 1)]
            for sub, value in writes:
                self.sdo_download(comm, sub, "<I" if sub == 1 else "<B", value, node)
        if (t := self.sdo_upload(comm, 2, "<B", node)) != 1:
            raise CanSetupError(f"{who}: 0x{comm:04X}:02 (transmission type) is {t}, not 1 "
                                "(every SYNC), and cannot be written: the loop needs the value "
                                "of every SYNC")
        if (got_id := self.sdo_upload(comm, 1, "<I", node)) & 0x800007FF != cob_id:
            raise CanSetupError(f"{who}: 0x{comm:04X}:01 (COB-ID) reads 0x{got_id:08X}, not "
                                f"0x{cob_id:03X} (valid): the PDO would not reach the rig")

    def _await_mode(self, mode: int) -> None:
        """0x6061 must follow 0x6060 (canopen's own mode setter only logs on a timeout)."""
        deadline = time.monotonic() + MODE_TIMEOUT_S
        shown = self.sdo_upload(0x6061, 0, "<b")
        while shown != mode:
            if time.monotonic() > deadline:
                raise CanSetupError(f"drive {self.cfg.node_id}: 0x6061 (modes of operation "
                                    f"display) shows {shown}, not {mode} (cyclic synchronous "
                                    f"torque), {MODE_TIMEOUT_S * 1000:.0f} ms after 0x6060 "
                                    f"was set")
            time.sleep(0.01)
            shown = self.sdo_upload(0x6061, 0, "<b")

    def _check_eds(self) -> None:
        """The EDS must describe every object the start-up and the PDOs use (PDO-mappable
        where mapped): a drive without them cannot run this rig, an EDS without them is
        another drive's."""
        if not len(self.od):
            return
        guarded = drive_watchdog.life_guarded(self.od)  # then 0x1016 and 0x1017 are not used
        missing = [f"0x{i:04X} ({OBJECT_NAMES[i]})" for i in OBJECT_NAMES
                   if i not in self.od and i not in OPTIONAL_OBJECTS + TPDO2[:2]
                   and not (guarded and i in (0x1016, 0x1017))]
        if 0x1016 not in self.od and not guarded:
            missing[0] += (": nothing would stop the drive if the host died (nor does it "
                           "have node guarding, 0x100C and 0x100D)")
        mapped = [e >> 16 for *_, entries in (RPDO1, TPDO1) for e in entries]
        if self.plan.tpdo2:
            missing += [f"0x{i:04X} (TPDO2)" for i in (0x1801, 0x1A01) if i not in self.od]
        missing += [f"0x{i:04X} (PDO-mappable)" for i in mapped
                    if i not in self.od or not getattr(self.od[i], "pdo_mappable", False)]
        if missing:
            raise CanSetupError(f"drive {self.cfg.node_id}: its EDS ({self.cfg.eds}) lacks "
                                f"{', '.join(missing)}, which this rig needs: a drive "
                                f"without them cannot run it (or the EDS is another drive's)")

    def _check_identity(self, node, od, identity: dict) -> None:
        """0x1018 vendor and product must be the EDS's (a wrong EDS, or a wrong device)."""
        if not len(od):
            return
        info = od.device_information
        want = {"vendor_id": info.vendor_number, "product_code": info.product_number}
        eds = self.cfg.eds if node is self.node else self.plan.nodes[node.id].eds
        for key, value in want.items():
            if value is not None and identity.get(key, value) != value:
                raise CanSetupError(
                    f"{self._who(node)}: 0x1018 reads {key.replace('_', ' ')} "
                    f"0x{identity[key]:08X}, its EDS ({eds}) says 0x{value:08X}: the wrong EDS "
                    f"in the rig file, or another device at node {node.id}")

    def _identity(self, node, od) -> dict:
        """0x1018: vendor id, product code, revision, serial (for the session manifest and
        the commissioning record); CiA 301 makes all but the vendor id optional, so those an
        EDS leaves out (ZeroErr's eDriver has no serial) are not asked for."""
        fields = ("vendor_id", "product_code", "revision", "serial")
        ident = od.get(0x1018) if len(od) else None
        return {name: self.sdo_upload(0x1018, i, "<I", node) for i, name in enumerate(fields, 1)
                if ident is None or i == 1 or i in ident}

    def read_error_history(self) -> list[int] | None:
        """0x1003, the drive's error history, newest first (None: the drive has no 0x1003,
        which CiA 301 leaves optional)."""
        if len(self.od) and 0x1003 not in self.od:
            return None
        with self.receiving_sdo():
            try:
                n = struct.unpack("<B", self.node.sdo.upload(0x1003, 0)[:1])[0]
            except SdoError:
                return None
            return [self.sdo_upload(0x1003, i, "<I") for i in range(1, n + 1)]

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

    def _who(self, node) -> str:
        return f"drive {self.cfg.node_id}" if node is None or node is self.node else (
            f"sensor node {node.id}")

    def sdo_download(self, index: int, sub: int, fmt: str, value: int, node=None) -> None:
        """Write an object of the drive (or of ``node``) by SDO: CanSetupError, worded, if
        it refuses."""
        node = node or self.node
        try:
            node.sdo.download(index, sub, struct.pack(fmt, value))
        except SdoError as e:
            raise CanSetupError(self._sdo_failed("writing", index, sub, e, node)) from e

    def sdo_upload(self, index: int, sub: int, fmt: str, node=None) -> int:
        """Read an object of the drive (or of ``node``) by SDO, unpacked with ``fmt``."""
        node = node or self.node
        try:
            raw = node.sdo.upload(index, sub)
        except SdoError as e:
            raise CanSetupError(self._sdo_failed("reading", index, sub, e, node)) from e
        size = struct.calcsize(fmt)
        return struct.unpack(fmt, raw[:size].ljust(size, b"\0"))[0]

    def _sdo_failed(self, doing: str, index: int, sub: int, e: Exception, node=None) -> str:
        od = self.od if node is None or node is self.node else node.object_dictionary
        name = OBJECT_NAMES.get(index, "object")
        if index in od:  # the EDS's name, down to the sub-index
            obj = od[index]
            name = obj.name
            if not isinstance(obj, ODVariable):
                with contextlib.suppress(KeyError):
                    name = f"{obj.name}: {obj[sub].name}"
        return f"{self._who(node)}: {doing} {name} (0x{index:04X}:{sub:02X}) failed: {e}"
