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

import time
from collections import Counter
from collections.abc import Callable
from functools import partial
from typing import Protocol

import numpy as np

from ...bus.sensors.plan import SensorPlan
from ...bus.sensors.xbus import PacketReader
from . import step, tables
from .step import Frame, FrameF, Group, Head, HeadF

_CYCLE, _MISSING = int(Head.CYCLE), int(Head.MISSING)


class SerialFeedLike(Protocol):
    """What the hub asks of a serial feed (:class:`.serial_feed.SerialFeed`, which imports
    the hub it commits to: the hub names only this)."""

    reader: PacketReader
    rejected: Counter

    def poll(self, wait_s: float) -> None: ...

    def close(self) -> None: ...


class SensorHub:
    """Every sensor feed's handler, keyed by frame, and the values they commit.

    The tick's share is ``begin_cycle`` when a SYNC goes out and one call per frame,
    ``handlers[key](data, now)``: the compiled step (step.frame), the one decoder of every
    frame. ``complete()`` tells when every frame the tick waits for has come. ``pdos``: the
    drive's TPDO2 and the sensor nodes' TPDO1s, (key, objects, label)."""

    def __init__(self, plan: SensorPlan, dt: float, pdos: list[tables.Pdo] | tuple = ()):
        self.plan, self.dt = plan, dt
        t = self.tables = tables.build(plan, list(pdos), dt)
        self.I, self.F = t.I, t.F
        self.h = step.view(self.I, self.F)  # the sections as named views of I and F
        self.quantities = t.quantities
        self._q = {q: k for k, q in enumerate(t.quantities)}
        self._g = {g: k for k, g in enumerate(t.groups)}
        self.group_of = {q: g for g, qs in plan.groups.items() for q in qs}
        # the tick's reads at plain int indices (numpy's scalars with an IntEnum: ~7 µs a sum)
        g0 = int(self.I[Head.GROUPS])
        self._group_at = {g: g0 + k * len(Group) + int(Group.AT) for g, k in self._g.items()}
        #: ``begin(now)``: a SYNC goes out (begin_cycle), as the tick calls it
        self.begin = partial(step.begin, self.I, self.F)
        self._rejected: Counter = Counter()  # what Python rejected (serial packets)
        #: a serial feed's [packets, latency-to-SYNC sum, max] (the check)
        self.stats: dict[str, list] = {}
        self.handlers: dict[int, Callable[[bytes, float], None]] = {
            key: partial(step.frame, self.I, self.F, i) for key, i in t.index.items()}
        self.serial: list[SerialFeedLike] = []  # serial_feed.SerialFeed: each commits here
        self._since = 0
        self._warm()

    def _warm(self) -> None:
        """Each compiled function called once on copies of the state: loaded (or compiled,
        the first time on a machine) now, not on a trial's first frame."""
        I, F = self.I.copy(), self.F.copy()  # noqa: E741
        step.begin(I, F, 0.0)
        for i in self.tables.index.values():
            step.frame(I, F, i, bytes(8), 0.0)
        step.commit(I, F, np.zeros(0, np.int64), np.zeros(0), np.zeros(0, np.int64))
        self.F[HeadF.SYNC_T] = time.perf_counter()  # latencies of frames before a first SYNC

    # ---- the tick's bookkeeping ------------------------------------------------------------
    def begin_cycle(self) -> None:
        """A SYNC goes out: frames from here are this cycle's. Awaited this cycle: the frames
        that came in each of the last two (a sensor that answers every SYNC); a 200 Hz IMU's
        never are, so no tick waits for a frame that is not due."""
        self.begin(time.perf_counter())

    @property
    def cycle(self) -> int:
        return self.I.item(_CYCLE)

    @property
    def missing(self) -> int:
        """Frames this cycle waits for that have not come."""
        return int(self.I[_MISSING])

    def complete(self) -> bool:
        """Every awaited frame of this cycle has come."""
        return self.I.item(_MISSING) <= 0

    def on_frame(self, key: int, data: bytes) -> bool:
        """A CAN frame (key: id, | EXTENDED for 29-bit); False when it is no sensor's."""
        handler = self.handlers.get(key)
        if handler is None:
            return False
        handler(bytes(data), time.perf_counter())
        return True

    def poll(self, wait_s: float) -> None:
        """Simulated time only, an IMU sample overdue: wait up to ``wait_s`` for the serial
        ports' next packets (their reader threads commit them; in real time the tick does
        nothing for them)."""
        for feed in self.serial:
            feed.poll(wait_s)

    def age(self, group: str) -> int:
        """SYNCs since the group's oldest quantity last had a good value."""
        I = self.I  # noqa: E741
        return I.item(_CYCLE) - I.item(self._group_at[group])

    # ---- what the step keeps, as Python values ---------------------------------------------
    @property
    def value(self) -> dict[str, float]:
        """Each quantity's newest good value."""
        return dict(zip(self.quantities, self.h.values.tolist(), strict=True))

    def values(self) -> list[float]:
        """The newest good values, in the order of ``quantities`` (the tick's read)."""
        return self.h.values.tolist()

    @property
    def at(self) -> dict[str, int]:
        """The SYNC count of each quantity's newest good value."""
        return dict(zip(self.quantities, self.h.at.tolist(), strict=True))

    @property
    def samples(self) -> dict[str, int]:
        """Complete new samples so far, per group (presence before enabling)."""
        return {g: int(self.h.groups[k, Group.SAMPLES]) for g, k in self._g.items()}

    @property
    def rejected(self) -> Counter:
        """Why values were not taken, and how often (the check, the enable's refusal)."""
        out: Counter = Counter()
        for text, n in zip(self.tables.reasons, self.h.reasons.tolist(), strict=True):
            if n:
                out[self._reason_text(text)] += n
        out.update(self._rejected)
        for feed in self.serial:
            out.update(dict(feed.rejected))  # a copy: its reader thread counts on
        return out

    def _reason_text(self, text: str) -> str:
        if not text.endswith(": length"):
            return text
        name = text[:-len(": length")]
        i = next(i for i, (m, _) in enumerate(self.tables.lengths) if m == name)
        bad = int(self.h.frames[i, Frame.BAD_LENGTH])
        return f"{text} {bad}, not {self.tables.lengths[i][1]}"

    def reject(self, why: str, samples: int = 1) -> None:
        """``samples`` values Python did not take (a serial packet)."""
        if samples:
            self._rejected[why] += samples

    # ---- Python's share: serial packets ----------------------------------------------------
    def serial_stats(self, label: str) -> list:
        """A serial feed's [packets, latency-to-SYNC sum, max], kept in place."""
        return self.stats.setdefault(label, [0, 0.0, 0.0])

    def note(self, s: list) -> None:
        """A serial packet, for its feed's statistics ``s``."""
        lat = time.perf_counter() - self.F[HeadF.SYNC_T]
        s[0] += 1
        s[1] += lat
        if lat > s[2]:
            s[2] = lat

    def commit(self, items: list[tuple[str, float]]) -> None:
        """These (quantity, value) are this cycle's (a serial packet's, from its reader
        thread)."""
        if items:
            step.commit(self.I, self.F, np.array([self._q[q] for q, _ in items], np.int64),
                        np.array([v for _, v in items], np.float64),
                        np.array(sorted({self._g[self.group_of[q]] for q, _ in items}),
                                 np.int64))

    # ---- the check -------------------------------------------------------------------------
    def reset_stats(self) -> None:
        """Count afresh (a trial, the commissioning run)."""
        h = self.h
        h.frames[:, Frame.N] = 0
        h.frames_f[:, FrameF.LAT_SUM] = h.frames_f[:, FrameF.LAT_MAX] = 0.0
        for s in self.stats.values():
            s[0], s[1], s[2] = 0, 0.0, 0.0
        h.reasons[:] = 0
        self._rejected.clear()
        for feed in self.serial:
            feed.rejected.clear()
        self._since = self.cycle

    def feed_stats(self) -> dict[str, tuple[int, float, float]]:
        """Per feed (a frame, a PDO, a port): frames, latency to the SYNC summed, its max."""
        h = self.h
        out = {}
        for i, label in enumerate(self.tables.labels):
            out[label] = (int(h.frames[i, Frame.N]), float(h.frames_f[i, FrameF.LAT_SUM]),
                          float(h.frames_f[i, FrameF.LAT_MAX]))
        out.update({k: (s[0], s[1], s[2]) for k, s in self.stats.items()})
        return out

    def summary(self) -> dict:
        """Per feed: frames, rate (over the SYNCs since ``reset_stats``), latency to the SYNC
        (mean, max); what was rejected and why; each quantity's source and newest value."""
        cycles = self.cycle - self._since
        feeds = {}
        for label, (n, lat_sum, lat_max) in self.feed_stats().items():
            feeds[label] = {"frames": n, "rate_hz": n / (cycles * self.dt) if cycles else 0.0,
                            "latency_ms_mean": lat_sum / n * 1e3 if n else None,
                            "latency_ms_max": lat_max * 1e3}
        bad = sum(f.reader.bad for f in self.serial)
        rejected = dict(self.rejected)
        if bad:
            rejected["serial packets with a bad checksum or length"] = bad
        return {"feeds": feeds, "rejected": rejected, "cycles": cycles,
                "values": self.value,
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
