"""An MTi's serial port (Xbus MTData2), read by a thread of its own so that the 1 kHz tick
never makes a system call for it.

Why a thread: on a tty the kernel hands received bytes to the reader through its work queue,
and a read that finds them waits for that hand-over; measured here on a pseudo-terminal, a
read with a packet waiting costs 30-35 µs of the tick and even an empty non-blocking read
8-15 µs at a 1 kHz cadence (bench/worker.py), against a 20 µs budget for the whole sensor
step. The reader thread sleeps in ``select`` (without the GIL), frames and parses the bytes
(PacketReader, the learned item layout) and queues each packet; the tick takes the queued
packets, checks their counters and clipping flags and commits them to the hub. A port that
fails (a cut cable, an adapter pulled out) is queued as its error, so the tick reports it in
order after the packets that came before it.
"""

from __future__ import annotations

import contextlib
import os
import select
import threading
from collections import deque

from ...bus.sensors.plan import SerialPlan
from ...bus.sensors.xbus import AXES, CLIP_BIT, PacketReader, layout_of, parse_mtdata2, parse_with
from .hub import SensorHub

MALFORMED = "malformed"  # a packet whose MTData2 items do not parse


class SerialFeed:
    """One MTi on one port: a packet with the next counter commits its axes unless the MTi
    flags them clipped; a repeated counter (frozen) or a skipped one is rejected."""

    def __init__(self, plan: SerialPlan, hub: SensorHub, port=None):
        import serial

        self.plan, self.hub = plan, hub
        try:
            self.port = port or serial.Serial(plan.port, plan.baudrate, timeout=0)
        except (serial.SerialException, OSError) as e:
            raise OSError(f"serial port {plan.port}: cannot open it ({e}); check the cable "
                          "and the port named in the rig file's sensors") from None
        # pyserial opened and configured the port (baud rate, raw mode); the reader thread
        # reads its descriptor directly (pyserial's read() costs ~15 µs a call here)
        self.fd = self.port.fileno()
        os.set_blocking(self.fd, False)
        self.reader = PacketReader()  # its ``bad``: damaged packets resynchronised past
        self.error: str | None = None
        self._last: int | None = None
        self.at = 0  # the SYNC count at its latest packet
        self.due = 1  # SYNCs between packets (the rig sets it from the IMU's rate)
        self.label = f"{plan.port} (MTData2)"
        self._take = [(q, data, AXES[axis], scale, 1 << CLIP_BIT[(data, axis)])
                      for q, data, axis, scale in plan.channels]
        self._queue: deque = deque()  # parsed packets (dicts), MALFORMED, or an OSError
        self._arrived = threading.Event()
        self._stop_r, self._stop_w = os.pipe()
        self._thread = threading.Thread(target=self._read_forever, daemon=True,
                                        name=f"serial {plan.port}")
        self._thread.start()

    # ---- the reader thread ----------------------------------------------------------------
    def _read_forever(self) -> None:
        reader, layout, empty = self.reader, None, 0
        while True:
            try:
                ready = select.select([self.fd, self._stop_r], [], [])[0]
                if self._stop_r in ready:
                    return
                chunk = os.read(self.fd, 4096)
            except BlockingIOError:
                continue
            except (OSError, ValueError) as e:  # EIO: a cut line; EBADF: closed under us
                self._put(OSError(str(e)))
                return
            if not chunk:  # readable yet nothing: the device has gone (as pyserial says)
                empty += 1
                if empty >= 3:
                    self._put(OSError("the port reports data but returns none (device "
                                      "disconnected?)"))
                    return
                continue
            empty = 0
            for data in reader.feed(chunk):
                p = parse_with(data, layout) if layout is not None else None
                if p is None:  # the first packet, or the MTi's items moved: parsed in full
                    try:
                        p = parse_mtdata2(data)
                        layout = layout_of(data)
                    except ValueError:
                        self._put(MALFORMED)
                        continue
                self._put(p)

    def _put(self, item: dict | str | OSError) -> None:
        self._queue.append(item)
        self._arrived.set()

    # ---- the tick -------------------------------------------------------------------------
    def poll(self, wait_s: float = 0.0) -> None:
        """Commit whatever packets have arrived; in simulated time (``wait_s`` > 0, a sample
        overdue) first wait up to ``wait_s`` for one."""
        if self.error is not None:
            return
        queue = self._queue
        if not queue:
            if wait_s <= 0:
                return
            self._arrived.wait(wait_s)
        self._arrived.clear()
        while queue:
            item = queue.popleft()
            if isinstance(item, OSError):
                self.error = f"serial port {self.plan.port} failed: {item} (cable cut?)"
                self.hub.rejected[self.error] += 1
                return
            self._packet(item)

    def _packet(self, p) -> None:
        hub = self.hub
        hub._note(self.label)
        self.at = hub.cycle
        if p is MALFORMED:
            hub.rejected[f"{self.label}: malformed"] += 1
            return
        c, last = p["counter"], self._last
        self._last = c
        if c is not None and last is not None and c != (last + 1) & 0xFFFF:
            hub.rejected[f"{self.label}: packet counter " + ("repeated (frozen)" if c == last
                                                             else "skipped")] += 1
            return
        status = p["status"] or 0
        values = []
        for q, item, axis, scale, clip in self._take:
            vector = p.get(item)
            if vector is None:
                hub.rejected[f"{self.label}: no {item} in the packet"] += 1
                continue
            if status & clip:
                hub.rejected[f"{q}: the MTi flags it clipped"] += 1
                continue
            values.append((q, vector[axis] * scale))
        if values:
            hub.commit(values)

    def close(self) -> None:
        with contextlib.suppress(OSError):
            os.write(self._stop_w, b"x")
        self._thread.join(1.0)
        for fd in (self._stop_r, self._stop_w):
            with contextlib.suppress(OSError):
                os.close(fd)
        with contextlib.suppress(Exception):  # closing a cut line
            self.port.close()
