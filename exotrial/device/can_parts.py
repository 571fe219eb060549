"""What the CAN rig's parts share: the state :class:`~.can_rig.CanRig` sets up, declared once.

The rig is split by concern (``can_startup``: the SDO side at connect; ``can_enable``: the
CiA 402 state machine; ``can_receive``: the frames read; ``can_rig``: the cyclic exchange).
Each part reads state the others own; this base names it with its type, so that a type
checker and a reader see what crosses them.
"""

from __future__ import annotations

import threading
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    import can
    import canopen
    from canopen.objectdictionary import ObjectDictionary

    from ..bus.can_settings import CanSettings
    from ..bus.sensors.plan import SensorPlan
    from ..sim.rig import SimRig
    from .sensors.hub import SensorHub


class CanParts:
    """The shared state of a CAN rig (set in ``CanRig.__init__``) and the cyclic methods the
    start-up and the state machine call."""

    cfg: CanSettings
    dt: float
    imu_rate_hz: float
    od: ObjectDictionary
    plan: SensorPlan
    hub: SensorHub
    serial_ports: dict
    bus: can.BusABC
    network: canopen.Network
    node: canopen.RemoteNode
    sensor_nodes: dict[int, canopen.RemoteNode]
    sensor_identity: dict[int, dict]
    simulation: SimRig | None
    simulated_time: bool
    fault: str | None
    enabled: bool
    coupled: bool
    tau: float
    statusword: int
    identity: dict
    error_history: list[int] | None
    bus_load: dict
    watchdog: dict
    drive_nmt: int | None
    guard_s: float
    _guard_msg: can.Message
    _guard_toggle: int | None
    _node_hb: dict[int, float]
    _drive_hb: float
    _imu_theta: float
    _lost: int
    _owed: int
    _owed_lock: threading.Lock
    _resetting: bool
    _reading: bool

    def _send_cyclic(self, controlword: int, per_mille: int) -> None:
        raise NotImplementedError  # can_rig.CanRig

    def _wait_reply(self) -> bool:
        raise NotImplementedError  # can_rig.CanRig

    def set_fault(self, text: str) -> None:
        raise NotImplementedError  # can_rig.CanRig
