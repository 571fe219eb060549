"""An in-process CAN link between the host and one simulated device, without thread handoffs.

python-can's virtual bus gives every end its own receive thread: one SYNC's answer then costs
four wake-ups of sleeping threads (the drive's notifier takes RPDO and SYNC, the host's takes
the TPDO, the host's loop wakes), which on this project's 2-core VMs measured 0.65 ms of a
1 ms period before any work was done (issue 12). A real drive is its own processor and
answers a SYNC within about 100 µs; what the simulation must keep is the order of frames and
that the host receives through its own, real receive path.

So the device's end runs the device in the sender's thread (the host's ``send`` returns once
the drive has taken the frame and queued its answers), and the host's end is a normal
:class:`can.BusABC` whose frames a python-can ``Notifier`` (canopen's) reads from a queue:
the host's code is exactly what it runs against a real interface. One wake-up remains per
answer (the host's receive thread), plus the loop's own.
"""

from __future__ import annotations

import queue
import time
from collections.abc import Callable

import can


class LinkBus(can.BusABC):
    """The host's end: ``send`` hands the frame to the device; ``recv`` reads its answers."""

    def __init__(self, channel: str = "exotrial-link", **kwargs):
        self.channel_info = f"in-process link {channel}"
        self._rx: queue.SimpleQueue = queue.SimpleQueue()
        #: the devices on the link (the drive, sensor nodes), each handed every host frame
        self._devices: list[Callable[[can.Message], None]] = []
        self._open = True
        super().__init__(channel=channel, **kwargs)

    def send(self, msg: can.Message, timeout: float | None = None) -> None:
        if not self._open:
            raise can.CanOperationError("the link is shut down")
        msg.timestamp = time.time()
        for device in self._devices:
            device(msg)

    def _recv_internal(self, timeout: float | None) -> tuple[can.Message | None, bool]:
        try:
            return self._rx.get(timeout=timeout), False
        except queue.Empty:
            return None, False

    def deliver(self, msg: can.Message) -> None:
        """A frame from the device onto the host's receive queue."""
        if self._open:
            msg.timestamp = time.time()
            self._rx.put(msg)

    def shutdown(self) -> None:
        self._open = False
        super().shutdown()


class DeviceEnd:
    """The device's end of a :class:`LinkBus`: what it sends reaches the host's queue; what
    the host sends is handed to ``attach``'s callback, in the host's thread."""

    def __init__(self, host: LinkBus):
        self.host = host

    def attach(self, on_frame: Callable[[can.Message], None]) -> None:
        self.host._devices.append(on_frame)

    def send(self, msg: can.Message, timeout: float | None = None) -> None:
        self.host.deliver(msg)

    def shutdown(self) -> None:
        self.host._devices.clear()


def link(channel: str = "exotrial-link") -> tuple[LinkBus, DeviceEnd]:
    """A host end and a device end joined to each other."""
    host = LinkBus(channel)
    return host, DeviceEnd(host)
