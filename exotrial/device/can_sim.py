"""``can_sim``: the CAN rig's code against a simulated CiA 402 drive and the rig file's own
sensors, simulated, on an in-process link (sim/can_link.py): a dry run of the whole CAN path
(start-up, PDOs, SYNC, heartbeats, every sensor as the rig file describes it) with nobody on
the rig. The drive is built from the rig file's EDS (by default the project's own), a CANopen
sensor node from its EDS, an MTi on a pseudo-terminal the host opens with pyserial; the host
checks all of it as it checks the real ones.
"""

from __future__ import annotations

import contextlib
from pathlib import Path
from typing import TYPE_CHECKING

from ..bus.can_settings import CanSettings
from .can_rig import CanRig

if TYPE_CHECKING:
    from ..sim.can_drive import SimulatedDrive


def can_sim_rig(settings: CanSettings, truth, subject, dt: float, seed: int,
                two_axis_imu: bool = False, sensors: dict | None = None,
                imu_rate_hz: float = 200.0) -> tuple[CanRig, SimulatedDrive]:
    """Returns (rig, simulated drive), the rig connected."""
    import serial

    from ..sim.can_drive import SimulatedDrive
    from ..sim.can_link import link
    from ..sim.canopen_sensor import SimulatedSensorNode
    from ..sim.drive_eds import EDS_PATH
    from ..sim.mti import SimulatedMti
    from ..sim.rig import SimRig
    from ..sim.sensor_outputs import SensorOutputs

    if not settings.eds:
        settings = settings.model_copy(update={"eds": str(EDS_PATH)})
    host, peer = link(f"exotrial-can-sim-{id(settings)}")
    sim = SimRig(truth, subject, dt, seed)
    rig = CanRig(settings, dt, bus=host, sensors=sensors, two_axis=two_axis_imu,
                 imu_rate_hz=imu_rate_hz)
    outputs = SensorOutputs(rig.plan)
    drive = SimulatedDrive(peer, sim, settings.node_id, settings.rated_torque_Nm,
                           settings.counts_per_rev, outputs, eds=Path(settings.eds or EDS_PATH))
    for nid, n in rig.plan.nodes.items():
        outputs.nodes[nid] = SimulatedSensorNode(peer, nid, n.eds)
    for port, p in rig.plan.serial.items():
        mti = outputs.mtis[port] = SimulatedMti(p)
        rig.serial_ports[port] = serial.Serial(mti.port_name, p.baudrate, timeout=0)
    rig.simulation = sim
    try:
        rig.connect()
    except BaseException:  # a refused start-up leaves no simulated device running
        drive.shutdown()
        with contextlib.suppress(Exception):
            rig.close()
        raise
    return rig, drive
