"""The loop's sensor values, decoded from the plan's frames, packets and PDOs, with their
freshness: each quantity's newest good value and the SYNC it came in.

What is not a measurement never updates a value (the loop then sees it age and trips
SENSOR_STALE at the rig file's limit, as for a sensor that stopped): a frame of the wrong
length; a status signal not in its valid values; a value at either end of its range (a
saturated sensor); a repeated counter (a frozen sensor) or a skipped one; frames of one
sample whose counters disagree; a drive or node object whose raw value has not changed for
``stuck_ms``; an MTi packet with a bad checksum or its clipping flag set for the axis used.
"""

from __future__ import annotations

import struct
import time
from collections import Counter
from collections.abc import Callable
from typing import Protocol

from ...bus.sensors.plan import MessagePlan, ObjectPlan, SensorPlan
from ...bus.sensors.xbus import PacketReader
from . import codegen


class SerialFeedLike(Protocol):
    """What the hub asks of a serial feed (:class:`.serial_feed.SerialFeed`, which imports
    the hub it commits to: the hub names only this)."""

    at: int
    due: int
    reader: PacketReader

    def poll(self, wait_s: float) -> None: ...

    def close(self) -> None: ...


class SensorHub:
    def __init__(self, plan: SensorPlan, dt: float):
        self.plan, self.dt = plan, dt
        self.quantities = tuple(plan.channels)
        self.value = dict.fromkeys(self.quantities, 0.0)
        self.at = dict.fromkeys(self.quantities, 0)  # SYNC count at the newest good value
        self.cycle = 0
        self.sync_t = time.perf_counter()
        self.samples = dict.fromkeys(plan.groups, 0)  # complete new samples, per group
        self._group_at = dict.fromkeys(plan.groups, 0)
        self._group_of = {q: g for g, qs in plan.groups.items() for q in qs}
        self.rejected: Counter = Counter()  # why values were not taken, for the check
        #: per feed (a frame, a PDO, a port): [frames, latency-to-SYNC sum, max] (the check)
        self.stats: dict[str, list] = {}
        self.handlers: dict[int, Callable[[bytes], None]] = {}
        self._arrived: dict[int, int] = {}
        self._streak: dict[int, int] = {}
        self.awaited: list[int] = []
        self._next: list[int] = []  # the frames the next cycle awaits
        self._last_counter: dict[int, int] = {}
        self._pending: dict[str, list] = {g: [None, {}] for g in plan.groups}  # counter, got
        self._group_counter: dict[str, int | None] = dict.fromkeys(plan.groups)
        self._counted = {g: sum(1 for m in plan.messages.values() if m.group == g and m.counter)
                         for g in plan.groups}
        for key, m in plan.messages.items():
            self.handlers[key] = self._message(m)
        self.serial: list[SerialFeedLike] = []  # serial_feed.SerialFeed: each commits here

    # ---- the tick's bookkeeping ------------------------------------------------------------
    def begin_cycle(self) -> None:
        """A SYNC goes out: frames from here are this cycle's. Awaited this cycle: the frames
        that came in each of the last two (a sensor that answers every SYNC); a 200 Hz IMU's
        never are, so no tick waits for a frame that is not due."""
        self.awaited, self._next = self._next, []
        self.cycle += 1
        self.sync_t = time.perf_counter()

    def complete(self) -> bool:
        """Every awaited frame of this cycle has come."""
        c, arrived = self.cycle, self._arrived
        return all(arrived[k] == c for k in self.awaited)

    def on_frame(self, key: int, data: bytes) -> bool:
        """A CAN frame (key: id, | EXTENDED for 29-bit); False when it is no sensor's."""
        handler = self.handlers.get(key)
        if handler is None:
            return False
        c, arrived = self.cycle, self._arrived
        last = arrived.get(key)
        if last == c - 1:
            streak = self._streak[key] = self._streak[key] + 1
            if streak >= 2:  # it came in each of the last two cycles: awaited in the next
                self._next.append(key)
        elif last != c:
            self._streak[key] = 1
        arrived[key] = c
        handler(data)
        return True

    def poll(self, wait_s: float = 0.0) -> None:
        """The serial ports' waiting bytes: non-blocking, or (simulated time only, when a
        sample is overdue) waiting up to ``wait_s`` for them: a pseudo-terminal hands bytes
        on through the kernel's work queue, later than the simulated clock would have it."""
        for feed in self.serial:
            # a packet is due one IMU period after the last: until a tick before that, nothing
            # is waiting and the port is not asked (an ioctl a tick saved)
            if wait_s > 0 or self.cycle - feed.at >= feed.due - 1:
                feed.poll(wait_s)

    def age(self, group: str) -> int:
        """SYNCs since the group's oldest quantity last had a good value."""
        return self.cycle - self._group_at[group]

    def _stats_of(self, label: str) -> list:
        """The feed's [frames, latency sum, latency max], kept in place (generated handlers
        hold it)."""
        return self.stats.setdefault(label, [0, 0.0, 0.0])

    def _note(self, label: str) -> None:
        lat = time.perf_counter() - self.sync_t
        s = self.stats.get(label)
        if s is None:
            s = self.stats[label] = [0, 0.0, 0.0]
        s[0] += 1
        s[1] += lat
        if lat > s[2]:
            s[2] = lat

    def commit(self, items: list[tuple[str, float]]) -> None:
        c, value, at, group_of = self.cycle, self.value, self.at, self._group_of
        touched = []
        for q, v in items:
            value[q] = v
            at[q] = c
            g = group_of[q]
            if g not in touched:
                touched.append(g)
        for g in touched:
            self._advance(g)

    # ---- DBC frames ------------------------------------------------------------------------
    def _advance(self, g: str) -> None:
        """The group's oldest quantity moved on: a new complete sample (presence counting)."""
        at, newest = self.at, self.cycle
        for q in self.plan.groups[g]:
            if at[q] < newest:
                newest = at[q]
        if newest > self._group_at[g]:
            self._group_at[g] = newest
            self.samples[g] += 1

    def _message(self, m: MessagePlan):
        """The frame's handler. Integer signals (the usual) are cut from the payload read
        once as an integer in each byte order (dbc.bit_field); a float or multiplexed signal
        takes its compiled decoder."""
        if any(s.message_signal.is_float or s.message_signal.multiplexer_ids
               for s in m.signals):
            return self._message_general(m)
        return codegen.message_handler(self, m, self._stats_of(m.name))

    def _message_general(self, m: MessagePlan):
        """The handler as a loop over the compiled decoders: for float and multiplexed
        signals, and the generated handlers' reference (tests hold the two equal)."""
        signals, status, counter, length = m.signals, m.status, m.counter, m.length
        label = m.name

        def take(data: bytes) -> None:
            self._note(label)
            if len(data) != length:
                self.rejected[f"{label}: length {len(data)}, not {length}"] += 1
                return
            for raw, valid, name in status:
                if raw(data) not in valid:
                    self.rejected[f"{label}: {name} invalid"] += 1
                    return
            values = []
            for s in signals:
                v = s.value(data)
                if v is None:  # multiplexed: not this frame's signal
                    continue
                if v <= s.lo or v >= s.hi:
                    self.rejected[f"{s.quantity}: at its range's end"] += 1
                    return
                values.append((s.quantity, v * s.factor * s.scale + s.offset))
            if counter is not None:
                self._assemble(m, counter[0](data), counter[1], values)
            elif values:
                self.commit(values)
        return take

    def _assemble(self, m: MessagePlan, c: int, modulus: int, values: list | None) -> None:
        """Frames of one sample (one counter value) are committed together, once all have
        come, their counters agreeing, the counter one on from the last sample's."""
        key, g, counters = m.key, m.group, self._last_counter
        if counters.get(key) == c:
            self.rejected[f"{m.name}: counter repeated (frozen)"] += 1
            return
        counters[key] = c
        pending = self._pending[g]
        got = pending[1]
        if pending[0] != c:
            pending[0] = c
            got.clear()
        got[key] = values
        if len(got) < self._counted[g]:
            return
        previous = self._group_counter[g]
        self._group_counter[g] = c
        parts = list(got.values())
        got.clear()
        if None in parts:
            return
        if previous is not None and c != (previous + 1) % modulus:
            self.rejected[f"{m.name}: counter skipped"] += 1
            return
        cycle, value, at = self.cycle, self.value, self.at
        for part in parts:
            for q, v in part:
                value[q] = v
                at[q] = cycle
        self._advance(g)

    # ---- PDOs (the drive's TPDO2, a sensor node's TPDO1) -----------------------------------
    def add_pdo(self, key: int, objects: list[ObjectPlan], label: str,
                generated: bool = True) -> None:
        fmt = "<" + "".join(o.fmt[1] for o in objects)
        size = struct.calcsize(fmt)
        unpack = struct.Struct(fmt).unpack_from
        if generated:
            self.handlers[key] = codegen.pdo_handler(self, objects, label,
                                                     self._stats_of(label), unpack, size)
            return
        last: dict[int, float] = {}
        changed: dict[int, int] = {}
        stuck = [None if o.stuck_ms is None else max(1, round(o.stuck_ms / 1000 / self.dt))
                 for o in objects]

        def take(data: bytes) -> None:
            self._note(label)
            if len(data) < size:
                self.rejected[f"{label}: fewer than {size} bytes"] += 1
                return
            values, c = [], self.cycle
            for i, (o, raw) in enumerate(zip(objects, unpack(data), strict=True)):
                if raw <= o.raw_lo or raw >= o.raw_hi:
                    self.rejected[f"{o.quantity}: at its range's end"] += 1
                    continue
                if raw != last.get(i):
                    last[i], changed[i] = raw, c
                elif (limit := stuck[i]) is not None and c - changed[i] >= limit:
                    self.rejected[f"{o.quantity}: unchanged for {o.stuck_ms:.0f} ms"] += 1
                    continue
                values.append((o.quantity, raw * o.scale + o.offset))
            if values:
                self.commit(values)
        self.handlers[key] = take

    def reset_stats(self) -> None:
        """Count afresh (a trial, the commissioning run)."""
        for s in self.stats.values():
            s[0], s[1], s[2] = 0, 0.0, 0.0
        self.rejected.clear()
        self._since = self.cycle

    def summary(self) -> dict:
        """Per feed: frames, rate (over the SYNCs since ``reset_stats``), latency to the SYNC
        (mean, max); what was rejected and why; each quantity's source and newest value."""
        cycles = self.cycle - getattr(self, "_since", 0)
        feeds = {}
        for label, (n, lat_sum, lat_max) in self.stats.items():
            feeds[label] = {"frames": n, "rate_hz": n / (cycles * self.dt) if cycles else 0.0,
                            "latency_ms_mean": lat_sum / n * 1e3 if n else None,
                            "latency_ms_max": lat_max * 1e3}
        bad = sum(f.reader.bad for f in self.serial)
        rejected = dict(self.rejected)
        if bad:
            rejected["serial packets with a bad checksum or length"] = bad
        return {"feeds": feeds, "rejected": rejected, "cycles": cycles,
                "values": dict(self.value),
                "sources": {q: {"source": c.source, "where": c.where, "feed": _feed(c)}
                            for q, c in self.plan.channels.items()}}


def _feed(c) -> str:
    """The stats label of a channel's feed (a message name, a PDO, a port)."""
    if c.source == "drive":
        return "drive TPDO2"
    if c.source == "canopen":
        return f"node {c.where.split()[1]} TPDO1"
    if c.source == "serial":
        return f"{c.where.split()[0]} (MTData2)"
    return c.where.split(".")[0]
