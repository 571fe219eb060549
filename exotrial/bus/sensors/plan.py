"""One resolved description of the rig's sensors, from the rig file: where each quantity comes
from, how its frames decode, its range. The host decodes with it (hub.py, the start-up's TPDO
configuration) and the simulated rig encodes with it (sim/sensor_outputs.py), so a lab dry-runs
its own sensor files before the hardware is wired.
"""

from __future__ import annotations

import struct
from dataclasses import dataclass, field
from pathlib import Path
from typing import NamedTuple

from canopen.objectdictionary import ObjectDictionary, ODVariable, import_od
from cantools.database.can import Message, Signal

from ..can_settings import PDO_MAX_BITS, CanSettings, canopen_ids
from . import dbc as dbcs
from .dbc import SensorFileError
from .spec import KIND, CanopenNode, CanSignal, DriveObject, SerialMti, parse_object
from .units import G, UnitError, si_factor

BUNDLED_DBC = Path(__file__).resolve().parents[2] / "bundled" / "dbc" / "exotrial-sensors.dbc"
EXTENDED = 1 << 31  # the key of a 29-bit frame: its id with this bit set
#: struct formats of the CANopen data types a PDO can carry (CiA 301 data type codes)
PDO_TYPES = {0x02: ("<b", 8), 0x03: ("<h", 16), 0x04: ("<i", 32), 0x05: ("<B", 8),
             0x06: ("<H", 16), 0x07: ("<I", 32), 0x08: ("<f", 32)}
GROUP = {"torque": "torque", "gyro": "imu", "acc": "imu", "acc_t": "imu", "acc_r": "imu"}


@dataclass
class Channel:
    """One quantity: where it comes from (for the manifest and the check) and its SI range."""

    quantity: str
    source: str
    where: str
    lo: float = -float("inf")
    hi: float = float("inf")


class Count(NamedTuple):
    """A message's counter: a sample spread over frames carries one value in all of them."""

    modulus: int
    name: str  # the signal's


class Status(NamedTuple):
    """A message's status signal: the raw values that say its values are measurements."""

    valid: frozenset
    name: str  # the signal's


@dataclass
class SignalPlan:
    quantity: str
    name: str
    message_signal: Signal
    factor: float  # DBC unit -> SI
    scale: float
    offset: float
    lo: float  # the signal's range, in DBC units: a value at either end is invalid
    hi: float


@dataclass
class MessagePlan:
    """A frame of the bus's DBC and what the loop takes from it."""

    name: str
    key: int
    length: int
    message: Message
    group: str
    signals: list[SignalPlan] = field(default_factory=list)
    counter: Count | None = None
    status: list[Status] = field(default_factory=list)
    defaults: dict = field(default_factory=dict)  # signal -> value, for the simulated encoder


@dataclass
class ObjectPlan:
    """A CANopen object in a TPDO: the drive's (TPDO2) or a sensor node's (its TPDO1)."""

    quantity: str
    index: int
    sub: int
    name: str
    fmt: str
    bits: int
    scale: float
    offset: float
    raw_lo: float
    raw_hi: float
    stuck_ms: float | None

    @property
    def entry(self) -> int:
        """The PDO mapping entry (CiA 301: index, sub-index, length in bits)."""
        return self.index << 16 | self.sub << 8 | self.bits


@dataclass
class NodePlan:
    node_id: int
    eds: str
    od: ObjectDictionary
    heartbeat_ms: int
    objects: list[ObjectPlan] = field(default_factory=list)


@dataclass
class SerialPlan:
    port: str
    baudrate: int
    #: (quantity, data, axis, scale) of each quantity the port delivers
    channels: list[tuple[str, str, str, float]] = field(default_factory=list)


@dataclass
class SensorPlan:
    channels: dict[str, Channel]
    messages: dict[int, MessagePlan]
    tpdo2: list[ObjectPlan]
    nodes: dict[int, NodePlan]
    serial: dict[str, SerialPlan]
    groups: dict[str, tuple[str, ...]]
    dbc: dict  # path and SHA-256 of the DBC in use

    def frames(self, dt: float, imu_period_s: float) -> list[tuple[int, float, bool]]:
        """(bytes, rate Hz, extended) of every sensor frame on the bus, for the bus load."""
        out = [(m.length, 1.0 / (dt if m.group == "torque" else imu_period_s),
                bool(m.key & EXTENDED)) for m in self.messages.values()]
        if self.tpdo2:
            out.append((sum(o.bits for o in self.tpdo2) // 8, 1.0 / dt, False))
        out += [(sum(o.bits for o in n.objects) // 8, 1.0 / dt, False)
                for n in self.nodes.values()]
        return out

    def manifest(self) -> dict:
        """What the session manifest records: each quantity's source, the DBC and its hash."""
        return {"dbc": self.dbc, "sources": {q: {"source": c.source, "where": c.where}
                                             for q, c in self.channels.items()}}


def needed(two_axis: bool) -> tuple[str, ...]:
    return ("torque", "gyro", "acc_t", "acc_r") if two_axis else ("torque", "gyro", "acc")


def legacy_sources(c: CanSettings, two_axis: bool) -> dict[str, CanSignal]:
    """Today's frames (the project's own DBC) for a quantity the rig file does not name."""
    counter = "Counter" if c.sensor_counter else None
    imu = "IMU_LINEAR" if two_axis else ("IMU_COUNTED" if c.sensor_counter else "IMU")
    torque = "TORQUE_COUNTED" if c.sensor_counter else "TORQUE"
    names = {"torque": f"{torque}.Torque", "gyro": f"{imu}.YawRate",
             "acc": f"{imu}.AngularAcceleration", "acc_t": f"{imu}.AX", "acc_r": f"{imu}.AY"}
    return {q: CanSignal(source="can", signal=names[q], counter=counter)
            for q in needed(two_axis)}


def build_plan(c: CanSettings, sources: dict, two_axis: bool,
               drive_od: ObjectDictionary | None = None) -> SensorPlan:
    """The rig's sensor plan; SensorFileError (with the rig-file key) says what to fix."""
    named = {q: s for q, s in sources.items() if s is not None}
    wrong = sorted(set(named) - set(needed(two_axis)))
    if wrong:
        mode = "two_axis_linear" if two_axis else "angular"
        raise SensorFileError(f"sensors.{wrong[0]}: not a quantity of imu mode '{mode}' (it "
                              f"uses {', '.join(needed(two_axis))})", ("sensors", wrong[0]))
    legacy = legacy_sources(c, two_axis)
    b = _Builder(c, drive_od)
    for q in needed(two_axis):
        src = named.get(q, legacy[q])
        own = q not in named
        if isinstance(src, CanSignal):
            b.can(q, src, own)
        elif isinstance(src, CanopenNode):
            b.node(q, src)
        elif isinstance(src, DriveObject):
            b.drive(q, src)
        elif isinstance(src, SerialMti):
            b.serial(q, src)
    b.check_ids()
    groups = {g: tuple(q for q in needed(two_axis) if GROUP[q] == g) for g in ("torque", "imu")}
    return SensorPlan(b.channels, b.messages, b.tpdo2, b.nodes, b.ports, groups, b.dbc_info)


class _Builder:
    def __init__(self, c: CanSettings, drive_od: ObjectDictionary | None):
        self.c, self.drive_od = c, drive_od
        self.channels: dict[str, Channel] = {}
        self.messages: dict[int, MessagePlan] = {}
        self.tpdo2: list[ObjectPlan] = []
        self.nodes: dict[int, NodePlan] = {}
        self.ports: dict[str, SerialPlan] = {}
        self._dbs: dict[Path, dbcs.Database] = {}
        self.dbc_info: dict = {}

    # ---- CAN signals (DBC) -----------------------------------------------------------------
    def _db(self, own: bool):
        path = BUNDLED_DBC if own or not self.c.dbc else Path(self.c.dbc)
        if path not in self._dbs:
            self._dbs[path] = dbcs.load_dbc(path)
            if not own:
                self.dbc_info = {"path": str(path), "sha256": dbcs.sha256(path)}
        return path, self._dbs[path]

    def can(self, q: str, src: CanSignal, own: bool) -> None:
        loc = ("sensors", q) if not own else ("can",)
        if not own and not self.c.dbc:
            raise SensorFileError(f"sensors.{q}: source can needs the bus's DBC: name it in "
                                  "can.dbc", ("sensors", q, "source"))
        path, db = self._db(own)
        msg, sig = dbcs.find(db, src.signal, path, loc + ("signal",) if not own else loc)
        key = self._key(msg, own)
        plan = self.messages.get(key)
        if plan is None:
            plan = self.messages[key] = MessagePlan(msg.name, key, msg.length, msg, GROUP[q])
            plan.defaults = {s.name: _default(s) for s in msg.signals}
        elif plan.group != GROUP[q]:
            raise SensorFileError(f"sensors.{q}: message {msg.name} also carries the "
                                  f"{plan.group} sensor: one frame, one sensor", loc)
        try:
            factor, unit_kind = si_factor(src.unit or sig.unit or "", KIND[q],
                                          scaled=src.scale != 1.0)
        except UnitError as e:
            raise SensorFileError(f"sensors.{q}: signal {msg.name}.{sig.name} of {path}: {e}",
                                  loc + ("signal",)) from None
        lo, hi = dbcs.value_range(sig)
        plan.signals.append(SignalPlan(q, sig.name, sig, factor, src.scale, src.offset, lo, hi))
        ends = sorted((lo * factor * src.scale + src.offset, hi * factor * src.scale
                       + src.offset))
        fid = f"0x{msg.frame_id:08X}" if msg.is_extended_frame else f"0x{key:03X}"
        self.channels[q] = Channel(q, "can" if not own else "exotrial frames",
                                   f"{msg.name}.{sig.name} (frame {fid}, {path.name})", *ends)
        for name, what in ((src.counter, "counter"), (src.status, "status")):
            if name:
                _, s = dbcs.find(db, name, path, loc + (what,), message=msg)
                self._mark(plan, what, msg, s, src.valid, q, loc)

    def _mark(self, plan: MessagePlan, what: str, msg, s, valid, q, loc) -> None:
        if what == "counter":
            modulus = int(s.maximum) + 1 if s.maximum and s.scale == 1 and s.offset == 0 else (
                1 << s.length)
            if plan.counter is not None and plan.counter.name != s.name:
                raise SensorFileError(f"sensors.{q}: message {msg.name} has counter "
                                      f"{plan.counter.name} already", loc + ("counter",))
            plan.counter = Count(min(modulus, 1 << s.length), s.name)
        elif all(st.name != s.name for st in plan.status):
            plan.status.append(Status(frozenset(valid), s.name))
            plan.defaults[s.name] = valid[0] * s.scale + s.offset if valid else 0

    def _key(self, msg, own: bool) -> int:
        if own:  # the project's frames: placeholders in the DBC, the ids from the rig file
            fid = self.c.torque_frame_id if msg.name.startswith("TORQUE") else self.c.imu_frame_id
            return fid
        return msg.frame_id | (EXTENDED if msg.is_extended_frame else 0)

    # ---- CANopen objects -------------------------------------------------------------------
    def _object(self, q: str, src: DriveObject, od: ObjectDictionary, whose: str,
                eds: str) -> ObjectPlan:
        index, sub = parse_object(src.object)
        loc = ("sensors", q, "object")
        var = od.get_variable(index, sub) if index in od else None
        if var is None:
            raise SensorFileError(f"sensors.{q}: {whose}'s EDS ({eds}) has no object "
                                  f"{src.object}: check the index and sub-index in its manual",
                                  loc)
        if not var.pdo_mappable:
            raise SensorFileError(f"sensors.{q}: {src.object} ({var.name}) in {eds} is not "
                                  "PDO-mappable: it cannot be read on every SYNC; choose a "
                                  "mappable object", loc)
        if var.data_type not in PDO_TYPES:
            raise SensorFileError(f"sensors.{q}: {src.object} ({var.name}) has data type "
                                  f"0x{var.data_type:04X}: a number type (INTEGER8-32, "
                                  "UNSIGNED8-32, REAL32) is needed", loc)
        fmt, bits = PDO_TYPES[var.data_type]
        lo, hi = _type_range(fmt, var)
        ends = sorted((lo * src.scale + src.offset, hi * src.scale + src.offset))
        self.channels[q] = Channel(q, src.source, f"{whose} {src.object} ({var.name})", *ends)
        return ObjectPlan(q, index, sub, var.name, fmt, bits, src.scale, src.offset, lo, hi,
                          src.stuck_ms)

    def drive(self, q: str, src: DriveObject) -> None:
        od = self.drive_od
        if od is None or not len(od):
            raise SensorFileError(f"sensors.{q}: a drive object needs the drive's EDS: name "
                                  "it in can.eds", ("sensors", q))
        self.tpdo2.append(self._object(q, src, od, "the drive", self.c.eds or "?"))
        self.channels[q].where += " in TPDO2"
        _fits(self.tpdo2, "TPDO2 of the drive", q)

    def node(self, q: str, src: CanopenNode) -> None:
        if src.node_id in (self.c.node_id, self.c.host_id):
            raise SensorFileError(f"sensors.{q}: node_id {src.node_id} is the "
                                  f"{'drive' if src.node_id == self.c.node_id else 'host'}'s",
                                  ("sensors", q, "node_id"))
        n = self.nodes.get(src.node_id)
        if n is None:
            try:
                od = import_od(src.eds, src.node_id)
            except Exception as e:  # noqa: BLE001 - any parse failure is the file's problem
                raise SensorFileError(f"sensors.{q}: {src.eds}: not a readable EDS "
                                      f"({type(e).__name__}: {e})", ("sensors", q, "eds")) from e
            n = self.nodes[src.node_id] = NodePlan(src.node_id, src.eds, od, src.heartbeat_ms)
            missing = [f"0x{i:04X}" for i in (0x1017, 0x1800, 0x1A00) if i not in od]
            if missing:
                raise SensorFileError(f"sensors.{q}: node {src.node_id}'s EDS ({src.eds}) "
                                      f"lacks {', '.join(missing)} (heartbeat producer, TPDO1): "
                                      "the rig cannot stream it on SYNC", ("sensors", q, "eds"))
        n.objects.append(self._object(q, src, n.od, f"node {src.node_id}", src.eds))
        self.channels[q].where += " in its TPDO1"
        _fits(n.objects, f"TPDO1 of node {src.node_id}", q)

    # ---- serial MTi ------------------------------------------------------------------------
    def serial(self, q: str, src: SerialMti) -> None:
        want = {"gyro": "rate_of_turn", "acc_t": "acceleration", "acc_r": "acceleration"}
        if q not in want:
            raise SensorFileError(f"sensors.{q}: an MTi measures rate of turn and linear "
                                  "acceleration, not angular acceleration: use imu mode "
                                  "two_axis_linear with acc_t and acc_r", ("sensors", q))
        if src.data != want[q]:
            raise SensorFileError(f"sensors.{q}: data must be {want[q]} for {q}",
                                  ("sensors", q, "data"))
        p = self.ports.setdefault(src.port, SerialPlan(src.port, src.baudrate))
        if p.baudrate != src.baudrate:
            raise SensorFileError(f"sensors.{q}: {src.port} at {src.baudrate} bit/s, and at "
                                  f"{p.baudrate} for another quantity", ("sensors", q))
        p.channels.append((q, src.data, src.axis, src.scale))
        self.channels[q] = Channel(q, "serial", f"{src.port} {src.data} {src.axis} (Xbus "
                                   "MTData2; the MTi flags its own clipping)")

    def check_ids(self) -> None:
        taken = canopen_ids(self.c.node_id, self.c.host_id)
        for nid in self.nodes:
            taken.update({0x080 + nid: f"node {nid}'s EMCY", 0x180 + nid: f"node {nid}'s TPDO1",
                          0x580 + nid: f"node {nid}'s SDO", 0x600 + nid: f"node {nid}'s SDO",
                          0x700 + nid: f"node {nid}'s heartbeat"})
        for key, m in self.messages.items():
            if key in taken:
                raise SensorFileError(f"frame {m.name} (0x{key:03X}) has {taken[key]}'s id: "
                                      "change the id in the DBC (or the node ids)", ("can",))


def _fits(objects: list[ObjectPlan], what: str, q: str) -> None:
    bits = sum(o.bits for o in objects)
    if bits > PDO_MAX_BITS:
        names = ", ".join(f"0x{o.index:04X}:{o.sub:02X} ({o.bits})" for o in objects)
        raise SensorFileError(f"sensors.{q}: {what} would carry {bits} bits ({names}), over "
                              f"CiA 301's {PDO_MAX_BITS}: choose smaller objects or fewer",
                              ("sensors", q, "object"))


def _type_range(fmt: str, var: ODVariable) -> tuple[float, float]:
    if fmt == "<f":
        return -float("inf"), float("inf")
    size = struct.calcsize(fmt) * 8
    signed = fmt[1] in "bhi"
    lo, hi = (-(1 << (size - 1)), (1 << (size - 1)) - 1) if signed else (0, (1 << size) - 1)
    if var.min is not None and var.max is not None:
        lo, hi = max(lo, var.min), min(hi, var.max)
    return float(lo), float(hi)


def _default(sig) -> float:
    """The value the simulated encoder gives a signal the loop does not use: its initial
    value, else 0 kept within its range."""
    lo, hi = dbcs.value_range(sig)
    v = sig.initial * sig.scale + sig.offset if sig.initial is not None else 0.0
    return min(max(v, lo), hi)


def saturation(plan: SensorPlan, needs: dict[str, tuple[float, str]]) -> list[str]:
    """Sensors whose range is smaller than what the rig needs of them in normal use."""
    out = []
    for q, c in plan.channels.items():
        need, why = needs.get(q, (0.0, ""))
        if c.lo > -need or c.hi < need:
            out.append(f"{q} ({c.where}) reads {c.lo:+.3g} to {c.hi:+.3g}, but {why} is "
                       f"±{need:.3g}: it would saturate in normal use")
    return out


def needs_of(torque_limit: float, velocity_limit: float, I_arm: float,
             radius_m: float | None) -> dict[str, tuple[float, str]]:
    """What each sensor must read in normal use: the torque cap, the velocity limit, the
    acceleration the torque cap alone gives the arm (torque_limit / I_arm); a linear axis at
    radius_m: that acceleration's tangential part or the centripetal term, plus 1 g."""
    acc = torque_limit / I_arm
    out = {"torque": (torque_limit, "the torque cap"),
           "gyro": (velocity_limit, "the velocity limit"),
           "acc": (acc, "the torque cap's acceleration of the arm")}
    if radius_m:
        out["acc_t"] = (radius_m * acc + G, "r·θ̈ + g at the torque cap")
        out["acc_r"] = (radius_m * velocity_limit**2 + G, "r·θ̇² + g at the velocity limit")
    return out
