"""Xsens' Xbus protocol: MTData2 packets (MT Low-Level Communication Protocol documentation).

A packet: preamble 0xFA, bus id 0xFF, message id (MTData2: 0x36), length (0xFF: a 2-byte
extended length follows), data, checksum (the sum of every byte after the preamble, checksum
included, is 0 mod 256). MTData2's data is a sequence of items: data identifier (XDI, 2 bytes,
big endian), size (1 byte), value (big endian). The loop uses PacketCounter (0x1020, uint16),
Acceleration (0x4020, 3 values, m/s²), RateOfTurn (0x8020, 3 values, rad/s) and StatusWord
(0xE020, uint32: bits 8-10 the accelerometer's x/y/z clipping, 11-13 the gyroscope's). The
XDI's low nibble sets the number format: float32 (0x0), fixed-point 12.20 (0x1), fixed-point
16.32 (0x2), float64 (0x3); its bits 2-3 the coordinate frame (ENU, NED, NWU), which the rig
file's ``scale`` (a sign) accounts for.
"""

from __future__ import annotations

import struct

PREAMBLE, BUS_ID, MTDATA2 = 0xFA, 0xFF, 0x36
XDI_PACKET_COUNTER, XDI_ACCELERATION, XDI_RATE_OF_TURN, XDI_STATUS = 0x1020, 0x4020, 0x8020, 0xE020
XDI_SAMPLE_TIME_FINE = 0x1060
#: the StatusWord's clipping flags (bit of each data, axis)
CLIP_BIT = {("acceleration", "x"): 8, ("acceleration", "y"): 9, ("acceleration", "z"): 10,
            ("rate_of_turn", "x"): 11, ("rate_of_turn", "y"): 12, ("rate_of_turn", "z"): 13}
DATA_XDI = {"acceleration": XDI_ACCELERATION, "rate_of_turn": XDI_RATE_OF_TURN}
AXES = {"x": 0, "y": 1, "z": 2}
VECTOR = {XDI_ACCELERATION: "acceleration", XDI_RATE_OF_TURN: "rate_of_turn"}
MAX_LENGTH = 2048


def _fixed(raw: bytes, fraction_bits: int) -> float:
    return int.from_bytes(raw, "big", signed=True) / float(1 << fraction_bits)


def _values(xdi: int, raw: bytes) -> tuple[float, ...]:
    """Three values of a vector item in the format its XDI's low nibble names."""
    fmt = xdi & 0x3
    if fmt == 0x0:
        return struct.unpack(">3f", raw[:12])
    if fmt == 0x3:
        return struct.unpack(">3d", raw[:24])
    if fmt == 0x1:  # 12.20: a signed 32-bit integer over 2^20
        return tuple(_fixed(raw[i:i + 4], 20) for i in range(0, 12, 4))
    # 16.32: 4 bytes of fraction, then the 2-byte signed integer part
    out = []
    for i in range(0, 18, 6):
        frac = int.from_bytes(raw[i:i + 4], "big")
        whole = int.from_bytes(raw[i + 4:i + 6], "big", signed=True)
        out.append(whole + frac / 2.0**32)
    return tuple(out)


def parse_mtdata2(data: bytes) -> dict:
    """The items the loop uses from one MTData2 message's data: ``counter`` (or None),
    ``acceleration`` and ``rate_of_turn`` (3-tuples, SI), ``status`` (uint32 or None)."""
    out: dict = {"counter": None, "status": None}
    i, n = 0, len(data)
    while i + 3 <= n:
        xdi, size = (data[i] << 8) | data[i + 1], data[i + 2]
        value = data[i + 3:i + 3 + size]
        i += 3 + size
        if len(value) < size:
            raise ValueError("an MTData2 item runs past the packet's end")
        group = xdi & 0xFFF0
        if group == XDI_PACKET_COUNTER and size == 2:
            out["counter"] = int.from_bytes(value, "big")
        elif group == XDI_STATUS and size == 4:
            out["status"] = int.from_bytes(value, "big")
        elif group in VECTOR:
            out[VECTOR[group]] = _values(xdi, value)
    return out


_FIXED = {XDI_PACKET_COUNTER: ("counter", struct.Struct(">H"), 2),
          XDI_STATUS: ("status", struct.Struct(">I"), 4)}
_VECTOR_FMT = {0x0: (struct.Struct(">3f"), 12), 0x3: (struct.Struct(">3d"), 24)}


def layout_of(data: bytes) -> tuple | None:
    """Where an MTi's items sit in its MTData2 data (an MTi sends the same items in the same
    order every sample, as configured): (length, ((offset, item header, key, unpacker),
    ...)), so later packets are read at those offsets without walking the items. None when
    an item the loop uses is in a fixed-point format (the general parser reads those)."""
    items, i, n = [], 0, len(data)
    while i + 3 <= n:
        xdi, size = (data[i] << 8) | data[i + 1], data[i + 2]
        group = xdi & 0xFFF0
        if group in _FIXED and size == _FIXED[group][2]:
            items.append((i, bytes(data[i:i + 3]), _FIXED[group][0], _FIXED[group][1]))
        elif group in VECTOR:
            fmt = _VECTOR_FMT.get(xdi & 0x3)
            if fmt is None or size != fmt[1]:
                return None
            items.append((i, bytes(data[i:i + 3]), VECTOR[group], fmt[0]))
        i += 3 + size
    return (n, tuple(items)) if i == n else None


def parse_with(data: bytes, layout: tuple) -> dict | None:
    """parse_mtdata2's result, read at the layout's offsets; None if the packet's items are
    not where the layout has them (the MTi was reconfigured: parse it in full)."""
    n, items = layout
    if len(data) != n:
        return None
    out: dict = {"counter": None, "status": None}
    for offset, header, key, unpack in items:
        if not data.startswith(header, offset):
            return None
        v = unpack.unpack_from(data, offset + 3)
        out[key] = v if len(v) == 3 else v[0]
    return out


class PacketReader:
    """Bytes in, MTData2 data out: finds the preamble, checks length and checksum, and
    resynchronises after a damaged packet (counted in ``bad``)."""

    def __init__(self) -> None:
        self.buf = bytearray()
        self.bad = 0

    def feed(self, chunk: bytes) -> list[bytes]:
        """Every complete MTData2 message's data in the buffer after ``chunk``."""
        if not self.buf and len(chunk) > 5 and chunk[0] == PREAMBLE and chunk[1] == BUS_ID:
            end = chunk[3] + 5  # the usual read: exactly one whole packet, nothing before it
            if chunk[3] != 0xFF and len(chunk) == end and not sum(chunk[1:]) & 0xFF:
                return [chunk[4:end - 1]] if chunk[2] == MTDATA2 else []
        self.buf += chunk
        out = []
        buf = self.buf
        while True:
            start = buf.find(PREAMBLE)
            if start < 0:
                buf.clear()
                break
            if start:
                del buf[:start]
            if len(buf) < 5:
                break
            if buf[1] != BUS_ID:
                del buf[:1]
                continue
            length, head = buf[3], 4
            if length == 0xFF:
                if len(buf) < 6:
                    break
                length, head = (buf[4] << 8) | buf[5], 6
            if length > MAX_LENGTH:
                self.bad += 1
                del buf[:1]
                continue
            end = head + length + 1
            if len(buf) < end:
                break
            if sum(buf[1:end]) & 0xFF:
                self.bad += 1  # damaged: look for the next preamble after this one
                del buf[:1]
                continue
            if buf[2] == MTDATA2:
                out.append(bytes(buf[head:head + length]))
            del buf[:end]
        return out


def packet(items: list[tuple[int, bytes]], mid: int = MTDATA2) -> bytes:
    """An Xbus packet of MTData2 items (XDI, value bytes), with its checksum."""
    data = b"".join(struct.pack(">HB", xdi, len(v)) + v for xdi, v in items)
    length = bytes([len(data)]) if len(data) < 0xFF else b"\xff" + struct.pack(">H", len(data))
    body = bytes([BUS_ID, mid]) + length + data
    return bytes([PREAMBLE]) + body + bytes([(-sum(body)) & 0xFF])


def mtdata2(counter: int, acc: tuple, gyro: tuple, status: int = 0,
            sample_time: int = 0) -> bytes:
    """One MTData2 packet as an MTi configured for the loop sends it (float32, ENU)."""
    return packet([(XDI_PACKET_COUNTER, struct.pack(">H", counter & 0xFFFF)),
                   (XDI_SAMPLE_TIME_FINE, struct.pack(">I", sample_time & 0xFFFFFFFF)),
                   (XDI_ACCELERATION, struct.pack(">3f", *acc)),
                   (XDI_RATE_OF_TURN, struct.pack(">3f", *gyro)),
                   (XDI_STATUS, struct.pack(">I", status))])
