"""A simulated CANopen sensor node (e.g. a measuring amplifier, CiA 404), from its EDS.

A canopen ``LocalNode`` with the object dictionary of the node's EDS, serving SDO with
canopen's checks and CiA 301's PDO rules (sim/canopen_slave.py); it follows NMT, produces its
heartbeat (0x1017) on its own clock, and on every SYNC the simulated drive processes sends its
TPDO1, as mapped, with the live values of the objects the sensor plan names (``sample``).
"""

from __future__ import annotations

import threading
import time
from pathlib import Path

import can
import canopen
from canopen.objectdictionary import import_od

from .can_link import DeviceEnd
from .canopen_slave import (
    ABORT,
    NMT_CODE,
    NMT_COMMAND,
    DriveValues,
    PdoRules,
    _Replies,
    device_values,
)


class SimulatedSensorNode(PdoRules):
    def __init__(self, bus: can.BusABC | DeviceEnd, node_id: int, eds: str | Path):
        from canopen.sdo.exceptions import SdoAbortedError

        self.bus, self.id = bus, node_id
        self.node = canopen.LocalNode(node_id, import_od(str(eds), node_id))
        device_values(self.node.object_dictionary)
        # replies go out through this node's own bus, not a canopen Network
        self.node.sdo.network = self.node.nmt.network = _Replies(self)  # type: ignore[assignment]
        self.od = DriveValues(self.node)
        self.nmt = "PRE-OPERATIONAL"
        self.inputs: dict[tuple[int, int], bytes] = {}
        self.inject: set[str] = set()  # "silent", "no_heartbeat"
        self._syncs = 0
        self.lock = threading.Lock()
        self._alive = True

        def refuse(index, subindex, od, data):
            why = self._refuse_write(index, subindex) or self._refuse_mapping(index, subindex,
                                                                              data)
            if why:
                raise SdoAbortedError(ABORT[why])
        self.node.add_write_callback(refuse)
        if hasattr(bus, "attach"):
            bus.attach(self.on_message_received)
            self.notifier = None
        else:
            self.notifier = can.Notifier(bus, [self], timeout=0.01)
        threading.Thread(target=self._beat, daemon=True).start()

    def send(self, arb: int, data: bytes) -> None:
        if "silent" not in self.inject:
            self.bus.send(can.Message(arbitration_id=arb, data=data, is_extended_id=False))

    def on_message_received(self, msg: can.Message) -> None:
        a, d = msg.arbitration_id, bytes(msg.data)
        with self.lock:
            if a == 0x000 and len(d) >= 2 and d[1] in (0, self.id):
                self.nmt = NMT_COMMAND.get(d[0], self.nmt)
                if d[0] in (0x81, 0x82):
                    self.od.reset_communication()
                self.send(0x700 + self.id, bytes([NMT_CODE[self.nmt]]))
            elif a == 0x600 + self.id and self.nmt != "STOPPED":
                self.node.sdo.on_request(a, d, msg.timestamp)

    def __call__(self, msg: can.Message) -> None:  # a python-can listener
        self.on_message_received(msg)

    def stop(self) -> None:
        """python-can's Listener protocol."""

    def on_error(self, exc: Exception) -> None:
        """python-can's Listener protocol: nothing to do here."""

    def sample(self, values: dict[tuple[int, int], bytes], stopped: bool = False) -> None:
        """A SYNC: the inputs sampled, TPDO1 sent if valid and synchronous."""
        with self.lock:
            self.inputs.update(values)
            self._syncs += 1
            if self.nmt == "OPERATIONAL" and not stopped and self.tpdo_valid(0x1800,
                                                                             self._syncs):
                self.send(0x180 + self.id, self.tpdo_payload(0x1800, self.inputs))

    def _beat(self) -> None:
        while self._alive:
            with self.lock:
                ms = self._u(0x1017, 0, "<H") if self._has(0x1017) else 0
                if ms and "no_heartbeat" not in self.inject:
                    self.send(0x700 + self.id, bytes([NMT_CODE[self.nmt]]))
            time.sleep((ms or 20) / 1000.0)

    def shutdown(self) -> None:
        self._alive = False
        if self.notifier is not None:
            self.notifier.stop()
