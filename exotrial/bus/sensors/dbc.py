"""DBC files through cantools: loaded once, each signal the loop needs resolved to its bits.

cantools reads the file (every layout it supports: 11/29-bit ids, little/big endian, signed,
unsigned, float, factor/offset, multiplexed). Its per-frame ``decode`` builds a dict of every
signal of the message (3-6 µs a frame here, bench/worker.py --sensors); the loop needs one or
two signals of a frame plus its raw counter and status values, so each signal's bit position,
as cantools parsed it, is turned once into a shift on the payload read as one integer
(:func:`bit_field`), which the compiled sensor step (device/sensors/step.py) reads.
tests/test_sensors.py checks the step against cantools' own decode on random frames of every
DBC in cantools' test suite and opendbc's.
"""

from __future__ import annotations

import difflib
import hashlib
import re
from pathlib import Path

import cantools
from cantools.database import Database, Message, Signal


class SensorFileError(ValueError):
    """A sensor description a rig cannot use; ``loc`` is the rig-file key it comes from."""

    def __init__(self, text: str, loc: tuple = ()):
        super().__init__(text)
        self.loc = loc


def load_dbc(path: Path, loc: tuple = ("can", "dbc")) -> Database:
    """The DBC as cantools reads it; a file it cannot read is one line with the file's line."""
    if not path.is_file():
        raise SensorFileError(f"{path}: no such DBC file", loc)
    try:
        db = cantools.database.load_file(str(path), database_format="dbc", strict=True)
        assert isinstance(db, Database)  # database_format="dbc": a CAN database
        return db
    except cantools.database.UnsupportedDatabaseFormatError as e:
        where = re.search(r"line (\d+), column (\d+)", str(e))
        at = f"{path}:{where.group(1)}:{where.group(2)}" if where else str(path)
        raise SensorFileError(f"{at}: not a DBC file cantools can read ({_plain(e)}); fix that "
                              "line, or name the bus's DBC in can.dbc", loc) from None
    except Exception as e:  # noqa: BLE001 - strict checks (overlapping signals, lengths)
        raise SensorFileError(f"{path}: cantools refuses it: {e}; fix the file", loc) from None


def _plain(e: Exception) -> str:
    return str(e).replace("DBC: ", "").strip('"')


def sha256(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def line_of(path: Path, message: Message) -> int | None:
    """The DBC line that defines the message (BO_ id NAME:), for messages."""
    pattern = re.compile(rf"^\s*BO_\s+\d+\s+{re.escape(message.name)}\s*:")
    for n, text in enumerate(path.read_text(encoding="cp1252", errors="replace").splitlines(), 1):
        if pattern.match(text):
            return n
    return None


def find(db: Database, name: str, path: Path, loc: tuple,
         message: Message | None = None) -> tuple[Message, Signal]:
    """MESSAGE.SIGNAL (or SIGNAL of ``message``) in the DBC; otherwise the closest names."""
    msg_name, _, sig_name = name.rpartition(".")
    if not msg_name:
        if message is None:
            raise SensorFileError(f"'{name}': write it as MESSAGE.SIGNAL (a message of "
                                  f"{path.name})", loc)
        msg_name = message.name
    try:
        msg = db.get_message_by_name(msg_name)
    except KeyError:
        close = difflib.get_close_matches(msg_name, [m.name for m in db.messages], 3)
        hint = f"; did you mean {', '.join(close)}?" if close else (
            f"; it has {', '.join(m.name for m in db.messages[:8])}")
        raise SensorFileError(f"'{name}': no message {msg_name} in {path}{hint}", loc) from None
    try:
        sig = msg.get_signal_by_name(sig_name)
    except KeyError:
        names = [s.name for s in msg.signals]
        close = difflib.get_close_matches(sig_name, names, 3)
        line = line_of(path, msg)
        at = f"{path}:{line}" if line else str(path)
        raise SensorFileError(f"'{name}': message {msg.name} ({at}) has no signal {sig_name}; "
                              f"its signals: {', '.join(close or names)}", loc) from None
    return msg, sig


def bit_field(sig: Signal, length_bytes: int) -> tuple[bool, int]:
    """(little endian, shift): the signal's raw value is (payload as one integer, in that byte
    order) >> shift, masked to its length. Little endian: the DBC start bit is the LSB's
    position. Big endian (Motorola): the start bit is the MSB's, in the byte-wise sawtooth
    numbering (bit 7 of byte 0 first); counted from the payload's first bit it sits at
    8·(start // 8) + 7 - start % 8, and the LSB ``length - 1`` bits later."""
    if sig.byte_order == "little_endian":
        return True, sig.start
    msb = 8 * (sig.start // 8) + 7 - sig.start % 8
    return False, 8 * length_bytes - 1 - (msb + sig.length - 1)


def raw_range(sig: Signal) -> tuple[float, float]:
    """The physical values the signal's bits can carry (before the DBC's min/max)."""
    if sig.is_float:
        return -float("inf"), float("inf")
    lo, hi = (-(1 << (sig.length - 1)), (1 << (sig.length - 1)) - 1) if sig.is_signed else (
        0, (1 << sig.length) - 1)
    ends = sorted((lo * sig.scale + sig.offset, hi * sig.scale + sig.offset))
    return float(ends[0]), float(ends[1])


def value_range(sig: Signal) -> tuple[float, float]:
    """The signal's range: the DBC's [min|max] where given (and not [0|0], "unset"), within
    what its bits can carry."""
    lo, hi = raw_range(sig)
    if sig.minimum is not None and sig.maximum is not None and (sig.minimum, sig.maximum) != (0, 0):
        lo, hi = max(lo, float(sig.minimum)), min(hi, float(sig.maximum))
    return lo, hi
