"""The sensor plan as the compiled step's tables (step.py): one row per frame, one per field
(a status, a signal, a multiplexer or the counter of a DBC message; an object of a PDO), one
per group.

Every DBC message is decoded by the step: integer fields of up to 57 bits at any offset (an
int64 holds them whole) or 64 bits on a byte boundary, IEEE 754 floats of 16, 32 or 64 bits,
multiplexed signals with the multiplexers that select them (a multiplexer's row before the
rows it selects). A field beyond that is refused here, with the signal named.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ...bus.sensors import dbc as dbcs
from ...bus.sensors.plan import MessagePlan, ObjectPlan, SensorPlan
from .step import (
    INCOMPLETE,
    Field,
    FieldF,
    Frame,
    FrameF,
    Group,
    Head,
    HeadF,
    Kind,
    Role,
)

WIDEST = 57  # bits of a field the step reads at any offset: with its offset in a byte, an int64
#: a PDO's (key, objects, label): the drive's TPDO2, a sensor node's TPDO1
Pdo = tuple[int, list[ObjectPlan], str]


class TableError(ValueError):
    """A signal the step cannot read (named, with why)."""


@dataclass
class Tables:
    I: np.ndarray  # noqa: E741 - the step's names
    F: np.ndarray
    quantities: tuple[str, ...]
    groups: tuple[str, ...]
    labels: list[str]  # per frame row: its feed's name in the statistics
    lengths: list[tuple[str, int]]  # per frame row: (a DBC message, its length) or ("", 0)
    reasons: list[str]  # what each rejection count counts
    index: dict[int, int] = field(default_factory=dict)  # frame key -> its row
    pdo_rows: dict[int, list[int]] = field(default_factory=dict)  # a PDO's objects' rows


class _Rows:
    """Rows of one section as lists of ints (or floats), laid out by their Layout."""

    def __init__(self, layout, fill=0):
        self.layout, self.fill, self.rows = layout, fill, []

    def add(self, **values) -> int:
        row = [self.fill] * len(self.layout)
        for name, v in values.items():
            row[self.layout[name]] = v
        self.rows.append(row)
        return len(self.rows) - 1

    def flat(self) -> list:
        return [v for row in self.rows for v in row]


class _Builder:
    """The sections as they are filled: frames, fields, groups, valid values, reasons."""

    def __init__(self, plan: SensorPlan):
        self.plan = plan
        self.quantities, self.groups = tuple(plan.channels), tuple(plan.groups)
        self.frames, self.frames_f = _Rows(Frame), _Rows(FrameF, 0.0)
        self.fields, self.fields_f = _Rows(Field), _Rows(FieldF, 0.0)
        self.group_rows = _Rows(Group)
        self.valid: list[int] = []
        self.reasons: list[str] = []
        self.t = Tables(np.zeros(0, np.int64), np.zeros(0), self.quantities, self.groups, [],
                        [], self.reasons)

    def reason(self, text: str) -> int:
        if text not in self.reasons:
            self.reasons.append(text)
        return self.reasons.index(text)

    def frame(self, key: int, label: str, length: tuple[str, int], **values) -> int:
        i = self.frames.add(FIRST=len(self.fields.rows), COUNTER=-1, LAST=-1, AWAITED=-1,
                            **values)
        self.frames_f.add()
        self.t.index[key] = i
        self.t.labels.append(label)
        self.t.lengths.append(length)
        return i

    def message(self, key: int, m: MessagePlan) -> None:
        """A DBC message's frame row and its fields: multiplexers, statuses, signals, the
        counter."""
        i = self.frame(key, m.name, (m.name, m.length), KIND=Kind.DBC, LENGTH=m.length,
                       GROUP=self.groups.index(m.group), R_LENGTH=self.reason(f"{m.name}: length"))
        row = self.frames.rows[i]
        muxes: dict[str, int] = {}
        for status in m.status:
            sig = m.message.get_signal_by_name(status.name)
            self._bit_field(m, sig, muxes, ROLE=Role.STATUS, VALID_FIRST=len(self.valid),
                            VALID_COUNT=len(status.valid),
                            REASON=self.reason(f"{m.name}: {status.name} invalid"))
            self.fields_f.add()
            self.valid += sorted(status.valid)
        for s in m.signals:
            sig = s.message_signal
            self._bit_field(m, sig, muxes, ROLE=Role.SIGNAL,
                            QUANTITY=self.quantities.index(s.quantity),
                            REASON=self.reason(f"{s.quantity}: at its range's end"))
            self.fields_f.add(SCALE=float(sig.scale), OFFSET=float(sig.offset), LO=s.lo,
                              HI=s.hi, K=s.factor * s.scale, O=s.offset)
        if m.counter is not None:
            sig = m.message.get_signal_by_name(m.counter.name)
            row[Frame.COUNTER] = self._bit_field(m, sig, muxes, ROLE=Role.COUNTER)
            self.fields_f.add()
            row[Frame.MODULUS] = m.counter.modulus
            row[Frame.R_FROZEN] = self.reason(f"{m.name}: counter repeated (frozen)")
            row[Frame.R_SKIPPED] = self.reason(f"{m.name}: counter skipped")
            row[Frame.R_INCOMPLETE] = self.reason(INCOMPLETE.format(name=m.name))
        row[Frame.COUNT] = len(self.fields.rows) - row[Frame.FIRST]

    def _bit_field(self, m: MessagePlan, sig, muxes: dict[str, int], **values) -> int:
        """A field's row (after the rows of the multiplexers that select it)."""
        readable(m, sig)
        mux = -1
        if sig.multiplexer_ids and values.get("ROLE") != Role.COUNTER:
            mux = self._multiplexer(m, sig.multiplexer_signal, muxes)
            values.update(MUX_FIRST=len(self.valid), MUX_COUNT=len(sig.multiplexer_ids))
            self.valid += sorted(sig.multiplexer_ids)
        little, shift = dbcs.bit_field(sig, m.length)
        return self.fields.add(LITTLE=int(little), SHIFT=shift, BITS=sig.length,
                               SIGNED=int(sig.is_signed), FLOAT=sig.length if sig.is_float else 0,
                               MUX=mux, **values)

    def _multiplexer(self, m: MessagePlan, name: str, muxes: dict[str, int]) -> int:
        """The row of the multiplexer ``name`` of ``m`` (added once, its own first)."""
        if name not in muxes:
            sig = m.message.get_signal_by_name(name)
            muxes[name] = self._bit_field(m, sig, muxes, ROLE=Role.MULTIPLEXER)
            self.fields_f.add()
        return muxes[name]

    def pdo(self, key: int, objects: list[ObjectPlan], label: str, dt: float) -> None:
        """A PDO's frame row and one field per object."""
        size = sum(o.bits for o in objects) // 8
        self.frame(key, label, ("", 0), KIND=Kind.PDO, LENGTH=size, COUNT=len(objects),
                   R_LENGTH=self.reason(f"{label}: fewer than {size} bytes"))
        offset, self.t.pdo_rows[key] = 0, []
        for o in objects:
            stuck = -1 if o.stuck_ms is None else max(1, round(o.stuck_ms / 1000 / dt))
            self.t.pdo_rows[key].append(self.fields.add(
                ROLE=Role.OBJECT, OFFSET=offset, SIZE=o.bits // 8,
                SIGNED=int(o.fmt[1].islower()), REAL=int(o.fmt[1] == "f"), MUX=-1,
                QUANTITY=self.quantities.index(o.quantity),
                REASON=self.reason(f"{o.quantity}: at its range's end"), STUCK=stuck,
                R_STUCK=self.reason(f"{o.quantity}: unchanged for {o.stuck_ms or 0:.0f} ms")))
            self.fields_f.add(SCALE=o.scale, OFFSET=o.offset, LO=o.raw_lo, HI=o.raw_hi,
                              LAST_RAW=float("nan"))
            offset += o.bits // 8

    def group_table(self) -> None:
        for g in self.groups:
            qs = [self.quantities.index(q) for q in self.plan.groups[g]]
            counted = sum(1 for m in self.plan.messages.values() if m.group == g and m.counter)
            self.group_rows.add(COUNTED=counted, NQ=len(qs), PEND_C=-1,
                                **{f"Q{k}": q for k, q in enumerate(qs)})


def readable(m: MessagePlan, sig) -> None:
    """TableError unless the step reads the signal: an integer of up to WIDEST bits at any
    offset or 64 on a byte boundary; a float of 16, 32 or 64 bits (64: on a byte boundary)."""
    _, shift = dbcs.bit_field(sig, m.length)
    aligned64 = sig.length == 64 and shift % 8 == 0
    if sig.multiplexer_ids and not (
            sig.multiplexer_signal
            and m.message.get_signal_by_name(sig.multiplexer_signal).is_multiplexer):
        raise TableError(f"{m.name}.{sig.name}: multiplexed (ids {sig.multiplexer_ids}), but "
                         "the DBC names no multiplexer signal (marked M) that selects it")
    if sig.is_float and sig.length not in (16, 32, 64):
        raise TableError(f"{m.name}.{sig.name}: a float of {sig.length} bits (IEEE 754 has "
                         "16, 32 and 64)")
    if sig.length > WIDEST and not aligned64:
        raise TableError(f"{m.name}.{sig.name}: {sig.length} bits starting at bit {shift} of "
                         f"the payload; the step reads up to {WIDEST} bits at any offset, or "
                         "64 on a byte boundary")


def build(plan: SensorPlan, pdos: list[Pdo], dt: float) -> Tables:
    """The tables of the plan's DBC messages and of ``pdos``."""
    b = _Builder(plan)
    for key, m in plan.messages.items():
        b.message(key, m)
    for key, objects, label in pdos:
        b.pdo(key, objects, label, dt)
    b.group_table()
    _lay_out(b)
    return b.t


def _lay_out(b: _Builder) -> None:
    """The sections one after another in I and F, their starts and sizes in the header."""
    t = b.t
    nq = len(t.quantities)
    sections = [("FRAMES", b.frames.flat()), ("FIELDS", b.fields.flat()),
                ("GROUPS", b.group_rows.flat()), ("AT", [0] * nq), ("VALID", b.valid),
                ("REASONS", [0] * len(t.reasons))]
    head = [0] * len(Head)
    ints: list[int] = []
    for name, values in sections:
        head[Head[name]] = len(Head) + len(ints)
        ints += values
    head[Head.N_FRAMES], head[Head.N_FIELDS] = len(b.frames.rows), len(b.fields.rows)
    head[Head.N_GROUPS], head[Head.N_QUANTITIES] = len(b.group_rows.rows), nq
    head[Head.N_VALID], head[Head.N_REASONS] = len(b.valid), len(t.reasons)
    floats = [0.0] * len(HeadF)
    for name, values in (("FRAMES_F", b.frames_f.flat()), ("FIELDS_F", b.fields_f.flat()),
                         ("VALUES", [0.0] * nq)):
        head[Head[name]] = len(floats)
        floats += values
    t.I = np.array(head + ints, dtype=np.int64)
    t.F = np.array(floats, dtype=np.float64)
