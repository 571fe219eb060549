"""The real rig over CAN: a CiA 402 drive (canopen) and the lab's own sensors.

Same calls as the simulated rig (``start_trial``, ``read``, ``write``, ``advance``,
``disable``), so :class:`~exotrial.device.trial.TrialLoop` and the safety run unchanged. The
start-up over SDO is :class:`~exotrial.device.can_startup.CanStartup`, the CiA 402 state
machine :class:`~exotrial.device.can_enable.CanEnable`, what each frame read means
:class:`~exotrial.device.can_receive.CanReceive`; the sensors are what
the rig file describes (device/sensors: DBC frames, drive objects in TPDO2, CANopen sensor
nodes, a serial MTi), decoded by :class:`~exotrial.device.sensors.hub.SensorHub`.

Every tick, from the control loop itself (never a background periodic sender that would keep
the last torque going if the loop froze): RPDO1 (controlword, target torque), SYNC, the host's
heartbeat (and every guard time a guard request, to a drive on node guarding); then the TPDO1
answer (statusword, position, torque actual) and the sensor frames of that SYNC. Once the drive
is up, the loop's own thread also reads the bus (canopen's receive thread, which serves the SDO
start-up, is stopped): a frame wakes the loop directly instead of waking a receive thread that
then wakes the loop, two thread hand-offs that cost more than half of a 1 ms period on a 2-core
machine (issue 12). Frames waiting at a tick are all read then, and a serial IMU's waiting
bytes.

Faults, each ending in the safe state (quick stop, torque 0) with a message: the drive's or a
sensor node's heartbeat lost (a guarded drive's answers to the guard requests), an EMCY (with
canopen's description of its code), the statusword fault bit, error frames or bus-off, TPDOs
lost several ticks in a row, the receive thread dead, a transmit that fails (queue full).
``fault`` holds the message; the trial loop trips on it the same tick.
"""

from __future__ import annotations

import hashlib
import struct
import threading
import time
from pathlib import Path
from time import perf_counter

import can
import canopen
from canopen.objectdictionary import ObjectDictionary, import_od
from pydantic import TypeAdapter

from ..bus.can_settings import (  # noqa: F401 - re-exported: the CAN rig's public names
    OBJECT_NAMES,
    OPTIONAL_OBJECTS,
    PRESENCE_SHARE,
    STATE_TIMEOUT_S,
    TPDO2,
    CanSettings,
    CanSetupError,
    bus_load,
    frame_bits,
    interpolation_period,
)
from ..bus.cia402 import (  # noqa: F401 - cia402_state re-exported
    CW_ENABLE,
    CW_FAULT_RESET,
    CW_QUICK_STOP,
    CW_SHUTDOWN,
    CW_SWITCH_ON,
    cia402_state,
)
from ..bus.sensors.plan import build_plan
from ..bus.sensors.spec import SensorSource
from ..channels import NO_MUSCLES
from . import drive_watchdog
from .can_enable import CanEnable
from .can_receive import CanReceive, emcy_text  # noqa: F401 - emcy_text re-exported
from .can_startup import CanStartup

SOURCES = TypeAdapter(dict[str, SensorSource | None])
SERIAL_WAIT_S = 0.005  # simulated time: the longest a tick waits for an overdue MTi packet
#: the part of a trial over which ``sensor_summary`` gives each quantity's mean, s (the
#: commissioning check's rest: nobody on the rig, the arm hanging, before the first pulse)
START_MEAN_S = (0.2, 2.0)


class CanRig(CanStartup, CanEnable, CanReceive, can.Listener):
    name = "can"

    def __init__(self, settings: CanSettings, dt: float, bus: can.BusABC | None = None,
                 sensors: dict | None = None, two_axis: bool = False,
                 imu_rate_hz: float = 200.0, serial_ports: dict | None = None):
        self.cfg, self.dt, self.imu_rate_hz = settings, dt, imu_rate_hz
        #: how long a tick waits for the SYNC's answer; the real-time worker caps it below the
        #: period, so a late answer costs a lost TPDO (counted), never an overrun period
        self.reply_timeout_s = settings.reply_timeout_ms / 1000.0
        #: the drive's object dictionary from its EDS (empty without one: nothing to check)
        self.od = (import_od(settings.eds, settings.node_id) if settings.eds
                   else ObjectDictionary())
        #: the sensors as the rig file describes them (what is not named: exotrial's frames)
        self.plan = build_plan(settings, SOURCES.validate_python(sensors or {}), two_axis,
                               self.od)
        self.imu_two_axis = two_axis
        self._init_sensors(settings, dt)
        self.serial_ports = serial_ports or {}  # port name -> an open port (can_sim's pty)
        self._init_bus(settings, bus)
        self._init_state(settings)

    def _init_sensors(self, settings: CanSettings, dt: float) -> None:
        """The sensor hub over the plan's frames, and where read() finds each quantity."""
        from .sensors.hub import SensorHub

        pdos = ([(TPDO2[2] + settings.node_id, self.plan.tpdo2, "drive TPDO2")]
                if self.plan.tpdo2 else [])
        pdos += [(0x180 + nid, n.objects, f"node {nid} TPDO1")
                 for nid, n in self.plan.nodes.items()]
        self.hub = SensorHub(self.plan, dt, pdos)
        self._sensor_frames = self.hub.handlers  # the hub's, read here once per frame
        qs = self.hub.quantities
        #: where read() finds the torque, the gyro rate and the angular acceleration (-1: none,
        #: a two-axis IMU's rig: 0.0, as its loop takes the accelerations from imu_linear)
        self._read_at = tuple(qs.index(q) if q in qs else -1 for q in ("torque", "gyro", "acc"))
        self._linear_at = tuple(qs.index(q) if q in qs else -1 for q in ("acc_t", "acc_r"))
        self._mean_from, self._mean_to = (round(t / dt) for t in START_MEAN_S)
        self._reads, self._start_sums = 0, [0.0] * len(qs)  # reads since reset_sensor_stats

    def _init_bus(self, settings: CanSettings, bus: can.BusABC | None) -> None:
        """The bus, canopen's network on it, the drive's and the sensor nodes' nodes."""
        self.bus = bus or can.Bus(interface=settings.interface, channel=settings.channel,
                                  bitrate=settings.bitrate, **settings.bus_options)
        self.bus_config = _bus_config(self.bus, settings)
        self.network = canopen.Network(self.bus)
        self.eds_info = ({"eds": settings.eds, "eds_sha256": hashlib.sha256(
            Path(settings.eds).read_bytes()).hexdigest()} if settings.eds else {})
        self.node = self.network.add_node(canopen.RemoteNode(settings.node_id, self.od))
        self.sensor_nodes = {nid: self.network.add_node(canopen.RemoteNode(nid, n.od))
                             for nid, n in self.plan.nodes.items()}
        self.sensor_identity: dict[int, dict] = {}
        self._node_hb = dict.fromkeys(self.plan.nodes, time.monotonic())
        # its receive thread is stopped once the drive is up: a short cycle lets it finish
        # within 10 ms, well inside the drive's heartbeat consumer time
        self.network.NOTIFIER_CYCLE = 0.01
        self.network.connect()
        assert self.network.notifier is not None  # connect() starts it
        self.network.notifier.add_listener(self)

    def _init_state(self, settings: CanSettings) -> None:
        """The rig's state before connect: nothing enabled, no fault, no frames yet."""
        self.fault: str | None = None
        self.enabled = False
        self.coupled = True
        self.tau = 0.0
        self.statusword = 0
        self.theta = self.torque_actual = 0.0
        self._lost = 0
        self._drive_hb = time.monotonic()
        self._imu_theta = 0.0
        self._reply = threading.Event()  # the SYNC answered (canopen's thread, at connect)
        self._replied = False  # the same, once the loop reads the bus itself
        # the frames that are the same every tick, built once
        self._sync_msg = can.Message(arbitration_id=0x080, is_extended_id=False, data=b"")
        self._beat_msg = can.Message(arbitration_id=0x700 + settings.host_id,
                                     is_extended_id=False, data=b"\x05")
        #: node guarding (a drive without a heartbeat consumer: drive_watchdog): the guard
        #: request every ``guard_s`` (0: not guarded), sent by the loop as its heartbeat is
        self.guard_s = 0.0
        self._guard_msg = can.Message(arbitration_id=0x700 + settings.node_id,
                                      is_extended_id=False, is_remote_frame=True, dlc=1)
        self._next_guard = 0.0
        self._guard_toggle: int | None = None  # the toggle bit of the drive's last answer
        # freshness: SYNCs sent, and the SYNC count at the drive's newest position
        self._cycle = self._pos_at = 0
        #: SYNCs whose TPDO has not come yet: the drive answers them in order, so a TPDO is
        #: this tick's answer only once every older one has arrived (a late answer to the
        #: previous SYNC must never pass for this one's: the observer would see the arm stop)
        self._owed = 0
        self._owed_lock = threading.Lock()  # the loop adds, the receive thread takes away
        self._resetting = False  # a fault reset is under way: the fault bit is expected
        self._reading = False  # the loop reads the bus (after connect), not canopen's thread
        self.simulation = None  # can_sim only: the simulated drive's rig (the subject's world)
        self.simulated_time = True  # the worker's clock (backend.open_backend sets it)
        self.identity: dict = {}  # 0x1018, read at connect
        self.error_history: list[int] | None = None  # 0x1003, read at connect
        self.bus_load: dict = {}  # the estimate made at connect
        self.watchdog: dict = {}  # how the drive stops when the host is lost (drive_watchdog)
        self.emcy_log: list[tuple[float, int]] = []  # (monotonic time, code) of each EMCY
        self.drive_nmt: int | None = None  # the NMT state its latest heartbeat reported
        self._drive_keys = {0x180 + settings.node_id, 0x080 + settings.node_id,
                            0x700 + settings.node_id}
        self._node_keys = {0x700 + nid: nid for nid in self.plan.nodes}
        self._node_keys.update({0x080 + nid: nid for nid in self.plan.nodes})

    # ---- the rig interface ----------------------------------------------------------------
    @property
    def drive_heard_at(self) -> float:
        """The monotonic time of the drive's newest heartbeat (or guard answer)."""
        return self._drive_hb

    def send_guard_request(self) -> None:
        """One guard request to a guarded drive (drive_watchdog)."""
        self.bus.send(self._guard_msg)

    def sensor_ages(self) -> tuple[float, float, float]:
        """How old the torque sensor's, the IMU's and the drive's position's newest good values
        are, s: the SYNCs sent since each last delivered (0 when it answered the latest)."""
        hub, dt = self.hub, self.dt
        return (hub.age("torque") * dt, hub.age("imu") * dt, (self._cycle - self._pos_at) * dt)

    def read(self) -> tuple[float, float, float, float]:
        v, (i_torque, i_gyro, i_acc) = self.hub.values(), self._read_at
        self._reads += 1
        if self._mean_from <= self._reads < self._mean_to:  # the start's means (summary)
            sums = self._start_sums
            for i, x in enumerate(v):
                sums[i] += x
        gyro, acc = v[i_gyro], (0.0 if i_acc < 0 else v[i_acc])
        if not self.coupled:  # the IMU on the ankle: angle by integrating its gyroscope
            self._imu_theta += self.dt * (gyro - self._imu_theta / 20.0)
            return self._imu_theta, 0.0, acc, gyro
        return self.theta, v[i_torque], acc, gyro

    def host_loss(self) -> dict:
        """Commissioning: the drive's own reaction to a lost host, measured (drive_watchdog)."""
        return drive_watchdog.host_loss(self)

    def drive_torque(self, commanded: float) -> float:
        """The drive's torque actual value (0x6077 in TPDO1, of the latest SYNC)."""
        return self.torque_actual

    def muscles(self) -> tuple[float, float, float]:
        """A person's muscles are not seen through the bus (EMG comes over LSL)."""
        return NO_MUSCLES

    def came_up(self) -> dict:
        return {"drive_identity": self.identity, "eds": self.eds_info,
                "watchdog": self.watchdog, "sensors": self.plan.manifest(),
                "sensor_nodes": self.sensor_identity, "bus": self.bus_config}

    def reset_sensor_stats(self) -> None:
        self.hub.reset_stats()
        self._reads, self._start_sums = 0, [0.0] * len(self.hub.quantities)

    def sensor_summary(self) -> dict:
        """The hub's (rates, latencies, rejections, sources, newest values) and each
        quantity's mean over ``START_MEAN_S`` of the trial (the value at rest in the check)."""
        n = min(self._reads, self._mean_to) - self._mean_from
        start = (dict(zip(self.hub.quantities, (x / n for x in self._start_sums), strict=True))
                 if n > 0 else {})
        return {**self.hub.summary(), "start_means": start}

    def keep_still(self) -> None:
        """A person is asked by the operator; can_sim's simulated subject here."""
        if self.simulation is not None:
            self.simulation.keep_still()

    def imu_linear(self) -> tuple[float, float]:
        """The two-axis IMU's newest sample (f_x, f_y), m/s²."""
        v, (i_t, i_r) = self.hub.values(), self._linear_at
        return v[i_t], v[i_r]

    def write(self, tau: float) -> None:
        self.tau = tau if self.enabled and self.fault is None else 0.0

    def show(self, e_x: float, cursor_speed: float, target_speed: float) -> None:
        """The subject display is the GUI's; a simulated subject (can_sim) is shown it here."""
        if self.simulation is not None:
            self.simulation.show(e_x, cursor_speed, target_speed)

    def advance(self) -> None:
        """This tick's transmit (RPDO, SYNC, host heartbeat) and the answer to the SYNC; then
        the drive's heartbeat judged, once every frame waiting has been read (after a stall of
        the host the drive's heartbeats and its EMCY are in the queue: judged before reading
        them, a host stall would read as the drive's silence; the fault's quick stop goes out
        the next tick, 1 ms later)."""
        # a fault: quick stop; UNCOUPLED or between trials: 'ready to switch on' (power off)
        cw = CW_QUICK_STOP if self.fault else (CW_ENABLE if self.enabled else CW_SHUTDOWN)
        per_mille = round(self.tau / self.cfg.rated_torque_Nm * 1000)
        self._send_cyclic(cw, max(-1000, min(1000, per_mille)))
        if self._wait_reply():
            self._lost = 0
        else:
            self._lost += 1
            if self._lost >= self.cfg.lost_tpdo_limit:
                self.set_fault(f"no TPDO from the drive for {self._lost} ticks")
        if self.bus.state == can.BusState.ERROR:
            self.set_fault("CAN bus-off")
        self._check_drive_heartbeat()

    def disable(self) -> None:
        """Quick stop and zero torque, now."""
        self.enabled, self.tau = False, 0.0
        self._send_cyclic(CW_QUICK_STOP, 0)  # a failed send is a fault; the drive's own
        # heartbeat consumer then stops it within its consumer time

    def idle(self) -> dict:
        """One bus cycle between trials: drive disabled, zero torque, RPDO + SYNC + host
        heartbeat, the drive's answer read and its heartbeat watched (see ``advance``)."""
        self.enabled, self.tau = False, 0.0
        if self.simulation is not None:  # can_sim: the simulated world waits between trials
            self.simulation.idle()
        self.advance()
        v = self.hub.value
        return {"theta": self.theta, "tau_s": v["torque"], "acc": v.get("acc", 0.0),
                "gyro": v["gyro"], "torque_drive": self.torque_actual,
                "drive": cia402_state(self.statusword), "statusword": self.statusword,
                "heartbeat_age_ms": (time.monotonic() - self._drive_hb) * 1000.0,
                "bus": self.bus.state.name}

    @property
    def difficulty(self) -> bool:
        """A person reports difficulty through the operator's button; a simulated one here."""
        return self.simulation is not None and self.simulation.difficulty

    def close(self) -> None:
        self.disable()
        for feed in self.hub.serial:
            feed.close()
        self.network.disconnect()


    # ---- helpers --------------------------------------------------------------------------
    def _send_cyclic(self, controlword: int, per_mille: int) -> None:
        c = self.cfg
        self._reply.clear()
        self._replied = False
        now = perf_counter()
        self.hub.begin(now)  # hub.begin_cycle
        with self._owed_lock:
            # that many owed: they are lost, not late. The loop has gone as many ticks without
            # a fresh angle and faults on the same tick (the lost-TPDO limit), so an old answer
            # arriving after this can never steer a running trial
            if self._owed >= c.lost_tpdo_limit:
                self._owed = 0
            self._owed += 1
            self._cycle += 1
        try:
            self.bus.send(can.Message(arbitration_id=0x200 + c.node_id, is_extended_id=False,
                                      data=struct.pack("<Hh", controlword, per_mille)))
            self.bus.send(self._sync_msg)
            self.bus.send(self._beat_msg)
            if self.guard_s and now >= self._next_guard:
                self._next_guard = now + self.guard_s
                self.bus.send(self._guard_msg)
        except can.CanError as e:  # e.g. transmit queue full
            self.set_fault(f"CAN transmit failed: {e}")

    def _wait_reply(self) -> bool:
        """Wait for this SYNC's answer; False when the drive's TPDO for it has not come."""
        if not self._reading:  # during connect: canopen's receive thread reads
            self._reply.wait(self.reply_timeout_s)
            return self._pos_at == self._cycle
        deadline = time.perf_counter() + self.reply_timeout_s
        while not self._replied:
            left = deadline - time.perf_counter()
            if left <= 0 or not self.receive(left):
                break
        while self.receive(0.0):  # whatever else has arrived (the IMU's frame, heartbeats)
            pass
        # simulated time: a serial IMU's packet, once due, waited for (its reader thread
        # commits it; in real time the tick does nothing for the port)
        if (self.hub.serial and self.simulated_time
                and self.hub.age("imu") * self.dt * self.imu_rate_hz > 1.0 - 1e-9):
            self.hub.poll(SERIAL_WAIT_S)
        return self._pos_at == self._cycle

def _bus_config(bus: can.BusABC, c: CanSettings) -> dict:
    """The bus as python-can resolved it (for the manifest): interface, channel, bit rate and
    the interface options passed through, plus what the bus reports of itself."""
    info = {"interface": c.interface, "channel": c.channel, "bitrate": c.bitrate,
            "options": dict(c.bus_options), "channel_info": getattr(bus, "channel_info", "")}
    protocol = getattr(bus, "protocol", None)
    if protocol is not None:
        info["protocol"] = getattr(protocol, "name", str(protocol))
    return info
