"""The sensor step, compiled: the one decoder of the sensor frames, one call per frame.

The 1 kHz tick's budget for its sensors is 20 µs at p99 (issue 27). At the loop's cadence
every line of Python pays two to four times its warm cost (the vCPU sleeps between ticks:
bench/worker.py --sensors prints the platform's own penalty), and a frame's handler written
out in Python cost ~4 µs in the loop; compiled, with the frame's layout as data, it costs
~1 µs. So each frame of the sensor plan (a DBC message: integer, float and multiplexed
signals; a PDO) is a row of tables (``tables.build`` fills them from what cantools and the
EDS resolved) and one compiled function, :func:`frame`, reads them: the frame's arrival (for
the tick's wake-up), its latency statistics, its decoding, the range and status checks, the
counter assembly of a sample spread over frames, the commit and the sample count. Nothing
else decodes a frame: its interpreted form (``frame.py_func``, or the module under
``NUMBA_DISABLE_JIT=1``) is the reference, and tests/test_sensors.py holds it to cantools'
own decoding.

All state lives in two arrays, ``I`` (int64) and ``F`` (float64), in sections whose starts
and sizes the header gives (``Head``); :func:`view` makes each section a named 2-D view
(``h.fields[r, Field.SHIFT]``), rows laid out by their ``Layout``. Two flat arrays keep the
call from Python cheap (a bundle of ten arrays would cost ~1.5 µs a frame to pass).
"""

from __future__ import annotations

from enum import auto
from typing import NamedTuple

import numpy as np

from ...jit.compiler import njit
from ...jit.layout import Layout


class Head(Layout):
    """``I[0:len(Head)]``: the hub's counters, and each section's start and rows."""

    CYCLE = auto()  # SYNCs sent
    MISSING = auto()  # frames this cycle waits for that have not come
    AWAITING = auto()  # frames the next cycle waits for
    FRAMES = auto()  # start of the frames' rows in I (``Frame``)
    FIELDS = auto()  # start of the fields' rows in I (``Field``)
    GROUPS = auto()  # start of the groups' rows in I (``Group``)
    AT = auto()  # start of each quantity's SYNC count at its newest good value, in I
    VALUES = auto()  # start of each quantity's newest good value, in F
    VALID = auto()  # start of the status signals' valid raw values and the mux ids, in I
    REASONS = auto()  # start of the rejection counts (tables.Tables.reasons), in I
    FRAMES_F = auto()  # ... and in F
    FIELDS_F = auto()
    N_FRAMES = auto()
    N_FIELDS = auto()
    N_GROUPS = auto()
    N_QUANTITIES = auto()
    N_VALID = auto()
    N_REASONS = auto()


class HeadF(Layout):
    """``F[0:len(HeadF)]``."""

    SYNC_T = auto()  # perf_counter at the latest SYNC


class Kind(Layout):
    """``Frame.KIND``."""

    DBC = auto()
    PDO = auto()


class Role(Layout):
    """``Field.ROLE``."""

    SIGNAL = auto()  # a quantity's value
    STATUS = auto()  # its raw value must be one of the valid ones
    COUNTER = auto()  # a sample spread over frames: all with the same counter
    OBJECT = auto()  # a PDO's object
    MULTIPLEXER = auto()  # selects which multiplexed fields a frame carries


class Frame(Layout):
    KIND = auto()
    LENGTH = auto()  # a DBC message's exact length; a PDO's least
    FIRST = auto()  # its fields' rows: FIRST .. FIRST + COUNT - 1
    COUNT = auto()
    GROUP = auto()  # a DBC message's group (its counter assembles that group's samples)
    COUNTER = auto()  # the counter field's row, or -1
    MODULUS = auto()
    R_LENGTH = auto()  # reasons: a wrong length, a repeated counter, a skipped one
    R_FROZEN = auto()
    R_SKIPPED = auto()
    R_INCOMPLETE = auto()  # a sample some of whose frames came with another counter
    BAD_LENGTH = auto()  # state from here: the latest wrong length
    LAST = auto()  # arrival: the cycle it last came in, cycles in a row, cycle awaited in
    STREAK = auto()
    AWAITED = auto()
    HAS_COUNTER = auto()  # a counter seen; its latest value
    LAST_COUNTER = auto()
    N = auto()  # frames seen (statistics)


class FrameF(Layout):
    LAT_SUM = auto()
    LAT_MAX = auto()


class Field(Layout):
    ROLE = auto()
    LITTLE = auto()  # DBC: byte order; the raw value is (payload >> SHIFT) & (2^BITS - 1)
    SHIFT = auto()  # of the payload read as one integer in that byte order (dbc.bit_field)
    BITS = auto()
    SIGNED = auto()
    FLOAT = auto()  # DBC: an IEEE 754 value of BITS bits (16, 32, 64); 0: an integer
    MUX = auto()  # DBC: the row of the multiplexer that selects it (-1: in every frame)
    MUX_FIRST = auto()  # ... and the multiplexer's raw values that select it, in VALID
    MUX_COUNT = auto()
    OFFSET = auto()  # PDO object: its first byte, bytes, REAL32
    SIZE = auto()
    REAL = auto()
    QUANTITY = auto()  # signals, objects: the quantity's index
    VALID_FIRST = auto()  # status: its valid raw values in the VALID section
    VALID_COUNT = auto()
    REASON = auto()  # status invalid, or a value at its range's end
    R_STUCK = auto()  # object: unchanged for STUCK cycles (-1: never judged stuck)
    STUCK = auto()
    CHANGED = auto()  # state: the cycle its raw value last changed
    RAW = auto()  # state: this frame's raw value (a multiplexer's, for its fields)
    PRESENT = auto()  # state: this frame carries it (its multiplexers select it)
    PEND_PRESENT = auto()  # state: ... and the pending sample's frame did


class FieldF(Layout):
    SCALE = auto()  # DBC: raw to the DBC's unit
    OFFSET = auto()
    LO = auto()  # the range: a value at either end is not a measurement
    HI = auto()
    K = auto()  # to SI and the rig file's scale, and its offset
    O = auto()  # noqa: E741 - as K, the step's names
    DECODED = auto()  # state: this frame's value, waiting for its checks
    PENDING = auto()  # a counted frame's value, waiting for its sample's other frames
    LAST_RAW = auto()  # object: its last raw value (NaN: none yet)


class Group(Layout):
    AT = auto()  # the SYNC count of its newest complete sample
    SAMPLES = auto()
    PEND_C = auto()  # the counter of the sample being assembled, frames of it got
    GOT = auto()
    HAS_PREV = auto()  # the last sample's counter
    PREV = auto()
    COUNTED = auto()  # frames with a counter carrying this group
    FRAMES_IN = auto()  # counted frames taken since the last sample was decided
    NQ = auto()  # its quantities' indices
    Q0 = auto()
    Q1 = auto()
    Q2 = auto()
    Q3 = auto()


FRAME, FRAME_F, FIELD, FIELD_F, GROUP = len(Frame), len(FrameF), len(Field), len(FieldF), len(Group)
#: the rejection of a sample whose frames' counters disagreed (it never completed)
INCOMPLETE = "{name}: sample incomplete (its frames' counters disagree)"
TWO_64 = 18446744073709551616.0  # 2^64: an unsigned 64-bit field read as int64


class Hub(NamedTuple):
    """The sections of ``I`` and ``F`` as named views (:func:`view`)."""

    frames: np.ndarray  #: rows of :class:`Frame`
    frames_f: np.ndarray  #: rows of :class:`FrameF`
    fields: np.ndarray  #: rows of :class:`Field`
    fields_f: np.ndarray  #: rows of :class:`FieldF`
    groups: np.ndarray  #: rows of :class:`Group`
    at: np.ndarray  #: each quantity's SYNC count at its newest good value
    values: np.ndarray  #: each quantity's newest good value
    valid: np.ndarray  #: the status fields' valid raw values, the mux ids
    reasons: np.ndarray  #: rejection counts


# counted where called from Python (the hub makes its views once), inlined without counting
# into the compiled step
@njit(inline=True, refcount=True)
def _rows(a, start, n, width):
    return a[start:start + n * width].reshape((n, width))


@njit(inline=True, refcount=True)
def view(I, F):  # noqa: E741 - the int state's name, as in the module's text
    """The sections of the state as named views (no copy): compiled code makes them per call,
    the hub once."""
    nf, nd = I[Head.N_FRAMES], I[Head.N_FIELDS]
    nq = I[Head.N_QUANTITIES]
    return Hub(_rows(I, I[Head.FRAMES], nf, FRAME), _rows(F, I[Head.FRAMES_F], nf, FRAME_F),
               _rows(I, I[Head.FIELDS], nd, FIELD), _rows(F, I[Head.FIELDS_F], nd, FIELD_F),
               _rows(I, I[Head.GROUPS], I[Head.N_GROUPS], GROUP),
               I[I[Head.AT]:I[Head.AT] + nq], F[I[Head.VALUES]:I[Head.VALUES] + nq],
               I[I[Head.VALID]:I[Head.VALID] + I[Head.N_VALID]],
               I[I[Head.REASONS]:I[Head.REASONS] + I[Head.N_REASONS]])


@njit(refcount=False)
def begin(I, F, now):  # noqa: E741
    """A SYNC goes out: frames from here are this cycle's; those that came in each of the
    last two cycles are waited for in this one."""
    I[Head.CYCLE] += 1
    I[Head.MISSING] = I[Head.AWAITING]
    I[Head.AWAITING] = 0
    F[HeadF.SYNC_T] = now


@njit(inline=True)
def _arrive(I, F, h, i, now):  # noqa: E741
    """The frame's arrival (the tick's wait) and its latency statistics."""
    fr, cy = h.frames[i], I[Head.CYCLE]
    if fr[Frame.LAST] != cy:
        if fr[Frame.AWAITED] == cy:
            I[Head.MISSING] -= 1
        if fr[Frame.LAST] == cy - 1:
            fr[Frame.STREAK] += 1
            if fr[Frame.STREAK] >= 2:
                fr[Frame.AWAITED] = cy + 1
                I[Head.AWAITING] += 1
        else:
            fr[Frame.STREAK] = 1
        fr[Frame.LAST] = cy
    fr[Frame.N] += 1
    ff = h.frames_f[i]
    lat = now - F[HeadF.SYNC_T]
    ff[FrameF.LAT_SUM] += lat
    if lat > ff[FrameF.LAT_MAX]:
        ff[FrameF.LAT_MAX] = lat


@njit(inline=True)
def _advance(h, g, cycle):
    """The group's oldest quantity moved on: a new complete sample (presence counting)."""
    gr = h.groups[g]
    newest = cycle
    for k in range(gr[Group.NQ]):
        a = h.at[gr[Group.Q0 + k]]
        if a < newest:
            newest = a
    if newest > gr[Group.AT]:
        gr[Group.AT] = newest
        gr[Group.SAMPLES] += 1


@njit(refcount=False)
def commit(I, F, qs, vs, groups):  # noqa: E741
    """Values ``vs`` of quantities ``qs`` are this cycle's (a serial packet's);
    ``groups``: those they belong to."""
    h = view(I, F)
    for k in range(len(qs)):
        h.values[qs[k]] = vs[k]
        h.at[qs[k]] = I[Head.CYCLE]
    for g in groups:
        _advance(h, g, I[Head.CYCLE])


@njit(inline=True)
def _raw(data, n, little, shift, bits, signed):
    """The field's raw integer: bits SHIFT.. of the payload read as one integer in its byte
    order (tables.build keeps a field within what an int64 holds: up to 57 bits at any
    offset, 64 bits on a byte boundary, read whole)."""
    lo = shift // 8
    hi = (shift + bits - 1) // 8
    acc = 0
    for k in range(lo, hi + 1):
        b = data[k] if little else data[n - 1 - k]
        acc |= b << (8 * (k - lo))
    if bits >= 64:
        return acc  # the two's complement pattern: signed as it is
    v = (acc >> (shift - 8 * lo)) & ((1 << bits) - 1)
    if signed and v & (1 << (bits - 1)):
        v -= 1 << bits
    return v


@njit(inline=True)
def _ieee(raw, bits):
    """An IEEE 754 binary16, binary32 or binary64 value from its bit pattern, exactly."""
    ebits, mbits = (5, 10) if bits == 16 else ((8, 23) if bits == 32 else (11, 52))
    bias = (1 << (ebits - 1)) - 1
    sign = -1.0 if (raw >> (bits - 1)) & 1 else 1.0
    e = (raw >> mbits) & ((1 << ebits) - 1)
    m = raw & ((1 << mbits) - 1)
    if e == (1 << ebits) - 1:
        return sign * np.inf if m == 0 else np.nan
    if e == 0:
        return sign * m * 2.0 ** (1 - bias - mbits)
    return sign * (m + (1 << mbits)) * 2.0 ** (e - bias - mbits)


@njit(inline=True)
def _number(f, raw):
    """A DBC field's raw bits as the number they carry (before its scale)."""
    if f[Field.FLOAT]:
        return _ieee(raw, f[Field.FLOAT])
    if raw < 0 and not f[Field.SIGNED]:
        return raw + TWO_64  # an unsigned 64-bit field beyond int64's range
    return float(raw)


@njit(inline=True)
def _selected(h, f):
    """The frame carries this field: it is not multiplexed, or its multiplexer is there and
    holds one of the field's ids."""
    m = f[Field.MUX]
    if m < 0:
        return True
    mux = h.fields[m]
    if not mux[Field.PRESENT]:
        return False
    for k in range(f[Field.MUX_FIRST], f[Field.MUX_FIRST] + f[Field.MUX_COUNT]):
        if h.valid[k] == mux[Field.RAW]:
            return True
    return False


@njit(inline=True)
def _status_ok(h, f):
    for k in range(f[Field.VALID_FIRST], f[Field.VALID_FIRST] + f[Field.VALID_COUNT]):
        if h.valid[k] == f[Field.RAW]:
            return True
    return False


@njit(inline=True)
def _decode(h, fr, data, n):
    """The DBC frame's fields in order (a multiplexer before what it selects): False if a
    status or a value rejects the frame (counted); the counter's raw value in its row."""
    for r in range(fr[Frame.FIRST], fr[Frame.FIRST] + fr[Frame.COUNT]):
        f, ff = h.fields[r], h.fields_f[r]
        f[Field.PRESENT] = _selected(h, f) or f[Field.ROLE] == Role.COUNTER
        if not f[Field.PRESENT]:
            continue
        f[Field.RAW] = _raw(data, n, f[Field.LITTLE], f[Field.SHIFT], f[Field.BITS],
                            f[Field.SIGNED] and not f[Field.FLOAT])
        role = f[Field.ROLE]
        if role == Role.STATUS and not _status_ok(h, f):
            h.reasons[f[Field.REASON]] += 1
            return False
        if role == Role.SIGNAL:
            v = _number(f, f[Field.RAW]) * ff[FieldF.SCALE] + ff[FieldF.OFFSET]
            if not (ff[FieldF.LO] < v < ff[FieldF.HI]):  # NaN too
                h.reasons[f[Field.REASON]] += 1
                return False
            ff[FieldF.DECODED] = v * ff[FieldF.K] + ff[FieldF.O]
    return True


@njit(refcount=False)
def frame(I, F, i, data, now):  # noqa: E741
    """Frame ``i`` of the tables has come with payload ``data`` at ``now``."""
    h = view(I, F)
    _arrive(I, F, h, i, now)
    fr = h.frames[i]
    n = len(data)
    if fr[Frame.KIND] == Kind.PDO:
        _pdo(h, fr, data, n, I[Head.CYCLE])
        return
    if n != fr[Frame.LENGTH]:
        fr[Frame.BAD_LENGTH] = n
        h.reasons[fr[Frame.R_LENGTH]] += 1
        return
    if not _decode(h, fr, data, n):
        return
    if fr[Frame.COUNTER] >= 0:
        _counted(h, fr, h.fields[fr[Frame.COUNTER], Field.RAW], I[Head.CYCLE])
        return
    _store(h, fr, FieldF.DECODED, Field.PRESENT, I[Head.CYCLE])
    _advance(h, fr[Frame.GROUP], I[Head.CYCLE])


@njit(inline=True)
def _store(h, fr, col, present, cycle):
    """The frame's signals it carried (``present``: this frame's, or its pending sample's)
    from column ``col`` are the quantities' values now."""
    for r in range(fr[Frame.FIRST], fr[Frame.FIRST] + fr[Frame.COUNT]):
        f = h.fields[r]
        if f[Field.ROLE] == Role.SIGNAL and f[present]:
            q = f[Field.QUANTITY]
            h.values[q] = h.fields_f[r, col]
            h.at[q] = cycle


@njit(inline=True)
def _hold(h, fr):
    """A counted frame's values wait for its sample's other frames."""
    for r in range(fr[Frame.FIRST], fr[Frame.FIRST] + fr[Frame.COUNT]):
        h.fields_f[r, FieldF.PENDING] = h.fields_f[r, FieldF.DECODED]
        h.fields[r, Field.PEND_PRESENT] = h.fields[r, Field.PRESENT]


@njit(inline=True)
def _counted(h, fr, c, cycle):
    """A frame of a sample spread over frames: its values wait until every counted frame of
    its group has come with the same counter, one on from the last sample's; a repeated
    counter is a frozen sensor."""
    if fr[Frame.HAS_COUNTER] and fr[Frame.LAST_COUNTER] == c:
        h.reasons[fr[Frame.R_FROZEN]] += 1
        return
    fr[Frame.HAS_COUNTER] = 1
    fr[Frame.LAST_COUNTER] = c
    g = fr[Frame.GROUP]
    gr = h.groups[g]
    if gr[Group.PEND_C] != c:
        gr[Group.PEND_C] = c
        gr[Group.GOT] = 0
    _hold(h, fr)
    gr[Group.GOT] += 1
    gr[Group.FRAMES_IN] += 1
    counted = gr[Group.COUNTED]
    if gr[Group.GOT] < counted:
        return
    has_prev, prev = gr[Group.HAS_PREV], gr[Group.PREV]
    gr[Group.HAS_PREV] = 1
    gr[Group.PREV] = c
    gr[Group.GOT] = 0
    # every sample lost is counted: the frames taken beyond this sample's were samples
    # that never completed (a wrong counter on one of their frames); counting only the
    # skip had said 1 where ~9 samples were lost
    h.reasons[fr[Frame.R_INCOMPLETE]] += (gr[Group.FRAMES_IN] - 1) // counted
    gr[Group.FRAMES_IN] = 0
    if has_prev and c != (prev + 1) % fr[Frame.MODULUS]:
        h.reasons[fr[Frame.R_SKIPPED]] += 1
        return
    for j in range(h.frames.shape[0]):  # the group's counted frames
        other = h.frames[j]
        if (other[Frame.KIND] == Kind.DBC and other[Frame.GROUP] == g
                and other[Frame.COUNTER] >= 0):
            _store(h, other, FieldF.PENDING, Field.PEND_PRESENT, cycle)
    _advance(h, g, cycle)


@njit(inline=True)
def _object(data, off, size, signed, real):
    """A PDO object's raw value (little endian, CiA 301), as a float (exact to 32 bits)."""
    acc = 0
    for k in range(size):
        acc |= data[off + k] << (8 * k)
    if real:
        return _ieee(acc, 32)
    if signed and acc & (1 << (8 * size - 1)):
        acc -= 1 << (8 * size)
    return float(acc)


@njit(inline=True)
def _pdo(h, fr, data, n, cy):
    """A PDO: each object at its range's end, or unchanged for its stuck time, is rejected
    alone; the others are taken."""
    if n < fr[Frame.LENGTH]:
        h.reasons[fr[Frame.R_LENGTH]] += 1
        return
    for r in range(fr[Frame.FIRST], fr[Frame.FIRST] + fr[Frame.COUNT]):
        f, ff = h.fields[r], h.fields_f[r]
        raw = _object(data, f[Field.OFFSET], f[Field.SIZE], f[Field.SIGNED], f[Field.REAL])
        if not (ff[FieldF.LO] < raw < ff[FieldF.HI]):  # NaN too
            h.reasons[f[Field.REASON]] += 1
            continue
        if raw != ff[FieldF.LAST_RAW]:
            ff[FieldF.LAST_RAW] = raw
            f[Field.CHANGED] = cy
        elif f[Field.STUCK] >= 0 and cy - f[Field.CHANGED] >= f[Field.STUCK]:
            h.reasons[f[Field.R_STUCK]] += 1
            continue
        q = f[Field.QUANTITY]
        h.values[q] = raw * ff[FieldF.SCALE] + ff[FieldF.OFFSET]
        h.at[q] = cy
    for g in range(h.groups.shape[0]):  # a group no value of this PDO moved stays as it is
        _advance(h, g, cy)
