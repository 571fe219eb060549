"""A random run of a bundled rig's sensor frames through the sensor hub (the compiled step),
for tests/test_sensors.py: run here and, with numba's JIT off, in a subprocess, it must give
the same values, ages, samples and rejections frame by frame."""

from __future__ import annotations

import random

from canopen.objectdictionary import import_od

from exotrial.bus.can_settings import TPDO2, CanSettings
from exotrial.bus.sensors.plan import build_plan
from exotrial.device.rigfile import load_rig
from exotrial.device.sensors.hub import SensorHub
from tests.conftest import ROOT


def random_run(name: str, ticks: int = 4000) -> tuple[list, set]:
    """Random frames, wrong lengths, counters that agree often enough to complete samples,
    PDOs held at one value (stuck); the hub's state after each frame, and the groups whose
    values come in frames (a serial IMU's do not)."""
    r = load_rig(name)
    od = import_od(str(ROOT / "exotrial/bundled/eds/exotrial-sim-drive.eds"), 1)
    named = {q: getattr(r.sensors, q) for q in r.sensors.sources()}
    c = r.can or CanSettings()
    plan = build_plan(c, named, r.imu.mode == "two_axis_linear", od)
    pdos = [(TPDO2[2] + c.node_id, plan.tpdo2, "drive TPDO2")] if plan.tpdo2 else []
    pdos += [(0x180 + nid, n.objects, f"node {nid} TPDO1") for nid, n in plan.nodes.items()]
    for _, objects, _ in pdos:
        for o in objects:
            o.stuck_ms = 5.0  # held 5 SYNCs: stuck
    hub = SensorHub(plan, 1e-3, pdos)
    rng = random.Random(name)
    sizes = {k: sum(o.bits for o in objects) // 8 for k, objects, _ in pdos}
    sizes.update({k: m.length for k, m in plan.messages.items()})
    keys = list(sizes)
    out = []
    for tick in range(ticks):
        if tick % 3 == 0:
            hub.begin_cycle()
        key = rng.choice(keys)
        data = _payload(rng, plan, key, sizes[key], tick)
        assert hub.on_frame(key, data)
        out.append((hub.value, hub.at, dict(hub.rejected), hub.samples, hub.missing,
                    {k: v[0] for k, v in hub.feed_stats().items()}))
    framed = {hub.group_of[s.quantity] for m in plan.messages.values() for s in m.signals}
    framed |= {hub.group_of[o.quantity] for _, objects, _ in pdos for o in objects}
    return out, framed


def _payload(rng: random.Random, plan, key: int, size: int, tick: int) -> bytes:
    data = bytearray(rng.getrandbits(8) for _ in range(size))
    if rng.random() < 0.9 and key in plan.messages:
        m = plan.messages[key]  # valid statuses, a counter that moves on every 12
        values = m.message.decode(bytes(data), decode_choices=False, scaling=False)
        for status in m.status:
            values[status.name] = rng.choice(sorted(status.valid))
        if m.counter:
            values[m.counter.name] = (tick // 12 + (tick > 2000)) % m.counter.modulus
        data = bytearray(m.message.encode(values, scaling=False, strict=False))
    if key not in plan.messages and (rng.random() < 0.1 or 1000 <= tick < 1300):
        data = bytearray(size)  # a PDO held at one raw value: stuck
    if rng.random() < 0.02:
        data = data[:-1]  # a frame of the wrong length
    return bytes(data)
