"""What the CAN rig receives: every frame judged as it is read, and the heartbeats watched.

The receive half of :class:`~exotrial.device.can_rig.CanRig`. During connect canopen's receive
thread calls :meth:`CanReceive.on_message_received`; once the drive is up the loop's own thread
reads the bus (:meth:`CanReceive._receive`) and passes each frame to the same method, and on to
canopen's node (its heartbeat and EMCY consumers). A drive's TPDO1 sets the angle, the
statusword and the torque actual value; a sensor frame goes to its compiled step
(``sensors/hub.py``); an EMCY, a statusword fault bit, a heartbeat out of NMT operational, an
error frame or a failed receive sets ``fault``, which the trial loop trips on the same tick.
"""

from __future__ import annotations

import math
import struct
import threading
import time
from collections.abc import Callable
from time import perf_counter

import can
from canopen.emcy import EmcyError

from ..bus.cia402 import SW_FAULT
from ..bus.sensors.plan import EXTENDED
from . import drive_watchdog
from .can_parts import CanParts


class CanReceive(CanParts):
    """Frames in: the drive's, the sensors', the sensor nodes'; and the heartbeat deadlines."""

    theta: float
    torque_actual: float
    _cycle: int
    _pos_at: int
    _replied: bool
    _reply: threading.Event
    emcy_log: list[tuple[float, int]]
    _drive_keys: set[int]
    _node_keys: dict[int, int]
    _sensor_frames: dict[int, Callable[[bytes, float], None]]

    def on_message_received(self, msg: can.Message) -> None:
        a, d = msg.arbitration_id, bytes(msg.data)
        if msg.is_error_frame:
            self.set_fault("CAN error frame on the bus")
            return
        key = a | EXTENDED if msg.is_extended_id else a
        if key in self._drive_keys:
            self._from_drive(a - self.cfg.node_id, d)
        elif (handler := self._sensor_frames.get(key)) is not None:
            handler(d, perf_counter())  # the sensor step's share of this frame (hub.py)
            self._answered()
        elif key in self._node_keys:
            self._from_sensor_node(a, self._node_keys[key], d)

    def _from_drive(self, function: int, d: bytes) -> None:
        if function == 0x180 and len(d) >= 6:
            sw, pos = struct.unpack_from("<Hi", d)
            self.statusword, self.theta = sw, pos * 2 * math.pi / self.cfg.counts_per_rev
            if len(d) >= 8:  # 0x6077, per mille of the rated torque
                self.torque_actual = (struct.unpack_from("<h", d, 6)[0]
                                      * self.cfg.rated_torque_Nm / 1000.0)
            with self._owed_lock:
                self._owed = max(0, self._owed - 1)
                if self._owed == 0:
                    self._pos_at = self._cycle
            self._answered()
            if sw & SW_FAULT and not self._resetting:
                self.set_fault(f"drive statusword fault bit set (0x{sw:04x})")
        elif function == 0x080 and len(d) >= 2:
            code = struct.unpack_from("<H", d)[0]
            if code:
                self.emcy_log.append((time.monotonic(), code))
                del self.emcy_log[:-100]
                self.set_fault(f"drive EMCY 0x{code:04x} ({emcy_text(code)})")
        elif function == 0x700:
            if self.guard_s and d:  # a guard answer: its toggle must alternate (CiA 301)
                toggle = d[0] & 0x80
                if toggle == self._guard_toggle:
                    return  # the same answer again: not a new sign of life
                self._guard_toggle = toggle
            self._drive_hb = time.monotonic()
            self.drive_nmt = d[0] & 0x7F if d else None
            if self._reading and self.drive_nmt not in (5, None) and not self._resetting:
                state = drive_watchdog.NMT_STATES.get(self.drive_nmt, self.drive_nmt)
                self.set_fault(f"drive left NMT operational (its heartbeat says {state})")

    def _from_sensor_node(self, a: int, nid: int, d: bytes) -> None:
        if a & 0x780 == 0x700:
            self._node_hb[nid] = time.monotonic()
            state = d[0] & 0x7F if d else None
            if self._reading and state not in (5, None) and not self._resetting:
                name = drive_watchdog.NMT_STATES.get(state, state)
                self.set_fault(f"sensor node {nid} left NMT operational ({name})")
        elif len(d) >= 2 and (code := struct.unpack_from("<H", d)[0]):
            self.set_fault(f"sensor node {nid} EMCY 0x{code:04x} ({emcy_text(code)})")

    def _answered(self) -> None:
        """Wake the tick once its SYNC is answered: the drive's TPDO1 and every sensor frame
        that answers each SYNC (which arrives first is the bus's choice)."""
        if self._pos_at == self._cycle and self.hub.complete():
            self._replied = True
            if not self._reading:
                self._reply.set()

    def on_error(self, exc: Exception) -> None:
        self.set_fault(f"CAN receive thread died: {exc}")

    def set_fault(self, text: str) -> None:
        if self.fault is None:
            self.fault = text

    def receive(self, timeout: float) -> bool:
        """One frame from the bus, if one comes within ``timeout``: to this rig and to
        canopen (its node's heartbeat and EMCY consumers); False when none came."""
        try:
            msg = self.bus.recv(timeout)
        except (can.CanError, OSError) as e:  # e.g. the interface went down
            self.set_fault(f"CAN receive failed: {e}")
            return False
        if msg is None:
            return False
        self.on_message_received(msg)
        if (msg.arbitration_id in self.network.subscribers and not msg.is_error_frame
                and not msg.is_remote_frame):  # canopen's node: heartbeat, EMCY (as its own
            # receive listener passes them)
            self.network.notify(msg.arbitration_id, msg.data, msg.timestamp)
        return True

    def _check_drive_heartbeat(self) -> None:
        now = time.monotonic()
        silent = now - self._drive_hb
        if self.guard_s:  # guarded: answers every guard time, judged over the life time
            if silent > drive_watchdog.answers_lost_after_ms(self.watchdog) / 1000.0:
                self.set_fault(f"drive's guard answers lost ({silent * 1000:.0f} ms)")
        elif silent > 3 * self.cfg.drive_heartbeat_ms / 1000.0:
            self.set_fault(f"drive heartbeat lost ({silent * 1000:.0f} ms)")
        for nid, seen in self._node_hb.items():
            if now - seen > 3 * self.plan.nodes[nid].heartbeat_ms / 1000.0:
                self.set_fault(f"sensor node {nid}'s heartbeat lost "
                                f"({(now - seen) * 1000:.0f} ms)")


def emcy_text(code: int) -> str:
    """canopen's description of an EMCY error code (CiA 301's table, by its error class)."""
    return EmcyError(code, 0, b"", 0.0).get_desc() or "no description in CiA 301's table"
