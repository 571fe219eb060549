"""The simulated rig's sensors, sent as the rig file describes them: the same sensor plan the
host decodes with (device/sensors/plan.py), encoded here. DBC frames are encoded by cantools
itself (what it encodes, the host's compiled decoders must read back), drive objects become
the values the drive's TPDO2 carries, a CANopen sensor node's objects its TPDO1's, an MTi's
axes MTData2 packets on a pseudo-terminal.

Faults, per sensor group ("torque", "imu") from a trial time on (``faults[group] = (kind,
at_s)``): ``stop`` (nothing sent), ``freeze`` (the same bytes again: counters stuck, a drive
object's raw value held), ``delay:N`` (values N samples old, counters in order: a lag no
freshness test can see), ``counter`` (the counter skips one), ``invalid`` (the status signal
says invalid, an MTi flags clipping; without a status: the value at its range's end).
"""

from __future__ import annotations

import math
import struct
from collections import deque

import can

from ..bus.sensors.plan import EXTENDED, MessagePlan, ObjectPlan, SensorPlan


class SensorOutputs:
    def __init__(self, plan: SensorPlan):
        self.plan = plan
        self.faults: dict[str, tuple[str, float]] = {}
        self.nodes: dict = {}  # node id -> SimulatedSensorNode (sim/canopen_sensor.py)
        self.mtis: dict = {}  # port -> SimulatedMti (sim/mti.py)
        self._n = dict.fromkeys(plan.groups, 0)  # samples sent, for the counters
        self._sent: dict[int, bytes] = {}
        self._history: dict[str, deque] = {}
        self._held: dict[tuple, bytes] = {}

    def _fault(self, group: str, t: float) -> str:
        kind, at = self.faults.get(group, ("", math.inf))
        return kind if t >= at else ""

    def _delayed(self, group: str, readings: dict, kind: str) -> dict:
        """Recent values are kept only for a delay injected; old ones once it is due."""
        configured = self.faults.get(group, ("",))[0]
        if not configured.startswith("delay:"):
            return readings
        history = self._history.setdefault(group, deque(maxlen=256))
        history.append(dict(readings))
        if kind.startswith("delay:"):
            return history[max(0, len(history) - 1 - int(kind.split(":")[1]))]
        return readings

    def emit(self, readings: dict, imu_sample: bool, t: float, drive) -> None:
        """This SYNC's sensor outputs (the IMU's only when it takes a sample)."""
        for group in self.plan.groups:
            if group == "imu" and not imu_sample:
                continue
            kind = self._fault(group, t)
            values = self._delayed(group, readings, kind)
            if kind == "stop":
                continue
            n = self._n[group] = self._n[group] + (2 if kind == "counter" else 1)
            for m in self.plan.messages.values():
                if m.group == group:
                    self._frame(m, values, n, kind, drive)
            for mti in self.mtis.values():
                if group == "imu":
                    mti.emit(values, n, kind)
        for o in self.plan.tpdo2:  # every SYNC (the drive samples its analog input)
            drive.inputs[(o.index, o.sub)] = self._raw(o, readings, t)
        for nid, node in self.nodes.items():
            node.sample({(o.index, o.sub): self._raw(o, readings, t)
                         for o in self.plan.nodes[nid].objects},
                        stopped=self.pdo_stopped(self.plan.nodes[nid].objects, t))

    def pdo_stopped(self, objects: list[ObjectPlan], t: float) -> bool:
        return any(self._fault(_group(o), t) == "stop" for o in objects)

    def _raw(self, o: ObjectPlan, readings: dict, t: float) -> bytes:
        kind = self._fault(_group(o), t)
        key = (o.index, o.sub)
        if kind == "freeze" and key in self._held:
            return self._held[key]
        raw = (readings[o.quantity] - o.offset) / o.scale
        raw = o.raw_hi if kind == "invalid" else min(max(raw, o.raw_lo), o.raw_hi)
        data = struct.pack(o.fmt, raw if o.fmt == "<f" else round(raw))
        self._held[key] = data
        return data

    def _frame(self, m: MessagePlan, readings: dict, n: int, kind: str, drive) -> None:
        if kind == "freeze" and m.key in self._sent:
            drive.send_frame(m.key, self._sent[m.key])
            return
        values = dict(m.defaults)
        for s in m.signals:
            v = (readings[s.quantity] - s.offset) / s.scale / s.factor
            values[s.name] = min(max(v, s.lo), s.hi)
        message = m.message
        if m.counter is not None:
            sig = message.get_signal_by_name(m.counter.name)
            values[sig.name] = (n % m.counter.modulus) * sig.scale + sig.offset
        if kind == "invalid":
            if m.status:
                sig = message.get_signal_by_name(m.status[0].name)
                bad = next(v for v in range(1 << sig.length) if v not in m.status[0].valid)
                values[sig.name] = bad * sig.scale + sig.offset
            else:
                for s in m.signals:
                    values[s.name] = s.hi
        data = message.encode(values, scaling=True, strict=False)
        self._sent[m.key] = data
        drive.send_frame(m.key, data)


def _group(o: ObjectPlan) -> str:
    return "torque" if o.quantity == "torque" else "imu"


def frame(key: int, data: bytes) -> can.Message:
    """A CAN message for a plan key (an id, | EXTENDED for a 29-bit one)."""
    ext = bool(key & EXTENDED)
    return can.Message(arbitration_id=key & ~EXTENDED if ext else key, data=data,
                       is_extended_id=ext)
