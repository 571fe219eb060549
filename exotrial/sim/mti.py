"""A simulated Xsens MTi on a pseudo-terminal: real bytes through the kernel's tty layer,
read by the host with pyserial as it reads a USB serial adapter.

Each IMU sample is one MTData2 packet (PacketCounter, SampleTimeFine, Acceleration,
RateOfTurn, StatusWord; float32, big endian, with its checksum: device/sensors/xbus.py), the
quantities the sensor plan names placed at their axes (``scale`` undone). Faults (see
sim/sensor_outputs.py): ``freeze`` sends the previous packet again (its counter repeated),
``counter`` skips one, ``invalid`` sets the StatusWord's clipping flag of each axis used,
``checksum`` damages the packet, and ``cut()`` closes the line (a cut cable).
"""

from __future__ import annotations

import contextlib
import fcntl
import os
import tty

from ..bus.sensors.plan import SerialPlan
from ..bus.sensors.xbus import AXES, CLIP_BIT, mtdata2


class SimulatedMti:
    def __init__(self, plan: SerialPlan):
        self.plan = plan
        self.master, self.slave = os.openpty()
        tty.setraw(self.slave)  # bytes as they are: no line discipline
        flags = fcntl.fcntl(self.master, fcntl.F_GETFL)
        fcntl.fcntl(self.master, fcntl.F_SETFL, flags | os.O_NONBLOCK)
        self.port_name = os.ttyname(self.slave)
        self._last = b""
        self.sent = self.dropped = 0
        self.closed = False

    def emit(self, readings: dict, n: int, kind: str = "") -> None:
        if self.closed:
            return
        if kind == "freeze" and self._last:
            self._write(self._last)
            return
        acc, gyro, status = [0.0, 0.0, 0.0], [0.0, 0.0, 0.0], 0
        for q, data, axis, scale in self.plan.channels:
            target = gyro if data == "rate_of_turn" else acc
            target[AXES[axis]] = readings[q] / scale
            if kind == "invalid":
                status |= 1 << CLIP_BIT[(data, axis)]
        packet = mtdata2(n, tuple(acc), tuple(gyro), status, sample_time=n * 100)
        if kind == "checksum":
            packet = packet[:-1] + bytes([(packet[-1] + 1) & 0xFF])
        self._last = packet
        self._write(packet)

    def _write(self, packet: bytes) -> None:
        try:
            os.write(self.master, packet)
            self.sent += 1
        except BlockingIOError:  # nobody reads: the tty's buffer is full, the packet is lost
            self.dropped += 1

    def cut(self) -> None:
        """The cable cut: the line closes; the host's next read fails."""
        self.closed = True
        with contextlib.suppress(OSError):
            os.close(self.master)

    def shutdown(self) -> None:
        if not self.closed:
            self.cut()
        with contextlib.suppress(OSError):
            os.close(self.slave)
