"""Each frame's handler written out as straight-line Python for its layout, once per plan.

The 1 kHz tick's budget for its sensors is 20 µs (issue 27), and a generic handler that
loops over a frame's fields spends most of that on the loop itself on a 2-core machine
(bench/worker.py --sensors). So for each DBC message and each PDO of the sensor plan, the
handler's source is generated from its layout (the bit fields, ranges and scales as the plan
resolved them from cantools and the EDS) and compiled with ``compile``/``exec``, as the
standard library's ``dataclasses`` builds its methods. Every number it uses is passed in as a
name (never formatted into the text), so the generated code computes exactly what the
general handlers compute (tests/test_sensors.py holds the two equal on random frames).
"""

from __future__ import annotations

import time

from ...bus.sensors import dbc as dbcs
from ...bus.sensors.plan import MessagePlan, ObjectPlan


def _stats(lines: list[str]) -> None:
    lines += ["    st[0] += 1", "    lat = perf() - hub.sync_t", "    st[1] += lat",
              "    if lat > st[2]:", "        st[2] = lat"]


def _build(name: str, lines: list[str], env: dict):
    code = compile("\n".join(lines) + "\n", f"<exotrial sensor handler {name}>", "exec")
    exec(code, env)  # noqa: S102 - source built here from the plan's numbers, passed by name
    return env["take"]


def message_handler(hub, m: MessagePlan, st: list):
    """The handler of a DBC message whose signals are integers, not multiplexed."""
    env = {"hub": hub, "st": st, "perf": time.perf_counter, "from_bytes": int.from_bytes,
           "rejected": hub.rejected, "value": hub.value, "at": hub.at, "advance": hub._advance,
           "assemble": hub._assemble, "m": m}
    lines = ["def take(data):"]
    _stats(lines)
    env["LEN_BAD"] = f"{m.name}: length "
    lines += [f"    if len(data) != {m.length}:",
              f"        rejected[LEN_BAD + str(len(data)) + ', not {m.length}'] += 1",
              "        return"]
    orders = set()
    body = []
    for i, (_, valid, name) in enumerate(m.status):
        sig = m.message.get_signal_by_name(name)
        little, shift = dbcs.bit_field(sig, m.length)
        word = "le" if little else "be"
        orders.add(word)
        env[f"VALID{i}"], env[f"STATUS{i}"] = valid, f"{m.name}: {name} invalid"
        body += [f"    if ({word} >> {shift}) & {(1 << sig.length) - 1} not in VALID{i}:",
                 f"        rejected[STATUS{i}] += 1", "        return"]
    out = []
    for i, s in enumerate(m.signals):
        sig = s.message_signal
        little, shift = dbcs.bit_field(sig, m.length)
        word = "le" if little else "be"
        orders.add(word)
        env.update({f"SC{i}": float(sig.scale), f"OF{i}": float(sig.offset), f"LO{i}": s.lo,
                    f"HI{i}": s.hi, f"K{i}": s.factor * s.scale, f"O{i}": s.offset,
                    f"END{i}": f"{s.quantity}: at its range's end"})
        body.append(f"    r{i} = ({word} >> {shift}) & {(1 << sig.length) - 1}")
        if sig.is_signed:
            body += [f"    if r{i} & {1 << (sig.length - 1)}:",
                     f"        r{i} -= {1 << sig.length}"]
        body += [f"    v{i} = r{i} * SC{i} + OF{i}", f"    if v{i} <= LO{i} or v{i} >= HI{i}:",
                 f"        rejected[END{i}] += 1", "        return"]
        out.append((s.quantity, f"v{i} * K{i} + O{i}"))
    if m.counter is not None:
        sig = m.message.get_signal_by_name(m.counter[2])
        little, shift = dbcs.bit_field(sig, m.length)
        word = "le" if little else "be"
        orders.add(word)
        items = ", ".join(f"({q!r}, {e})" for q, e in out)
        body += [f"    assemble(m, ({word} >> {shift}) & {(1 << sig.length) - 1}, "
                 f"{m.counter[1]}, [{items}])"]
    else:
        body.append("    cy = hub.cycle")
        for q, e in out:
            body += [f"    value[{q!r}] = {e}", f"    at[{q!r}] = cy"]
        body.append(f"    advance({m.group!r})")
    if "le" in orders:
        lines.append("    le = from_bytes(data, 'little')")
    if "be" in orders:
        lines.append("    be = from_bytes(data, 'big')")
    return _build(m.name, lines + body, env)


def pdo_handler(hub, objects: list[ObjectPlan], label: str, st: list, unpack, size: int):
    """The handler of a PDO (the drive's TPDO2, a sensor node's TPDO1)."""
    env = {"hub": hub, "st": st, "perf": time.perf_counter, "rejected": hub.rejected,
           "value": hub.value, "at": hub.at, "advance": hub._advance, "unpack": unpack,
           "last": [None] * len(objects), "changed": [0] * len(objects),
           "SHORT": f"{label}: fewer than {size} bytes"}
    lines = ["def take(data):"]
    _stats(lines)
    lines += [f"    if len(data) < {size}:", "        rejected[SHORT] += 1", "        return",
              "    " + "".join(f"r{i}, " for i in range(len(objects))) + "= unpack(data)",
              "    cy = hub.cycle"]
    groups = []
    for i, o in enumerate(objects):
        stuck = None if o.stuck_ms is None else max(1, round(o.stuck_ms / 1000 / hub.dt))
        env.update({f"RL{i}": o.raw_lo, f"RH{i}": o.raw_hi, f"S{i}": o.scale,
                    f"O{i}": o.offset, f"END{i}": f"{o.quantity}: at its range's end",
                    f"STUCK{i}": f"{o.quantity}: unchanged for {o.stuck_ms or 0:.0f} ms"})
        take = [f"        value[{o.quantity!r}] = r{i} * S{i} + O{i}",
                f"        at[{o.quantity!r}] = cy"]
        lines += [f"    if r{i} <= RL{i} or r{i} >= RH{i}:", f"        rejected[END{i}] += 1",
                  f"    elif r{i} != last[{i}]:", f"        last[{i}] = r{i}",
                  f"        changed[{i}] = cy"] + take
        if stuck is not None:
            lines += [f"    elif cy - changed[{i}] >= {stuck}:", f"        rejected[STUCK{i}] += 1"]
        lines += ["    else:"] + take
        group = "torque" if o.quantity == "torque" else "imu"
        if group not in groups:
            groups.append(group)
    lines += [f"    advance({g!r})" for g in groups]
    return _build(label, lines, env)
