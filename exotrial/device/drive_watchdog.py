"""What the drive does when the host dies: configured where the dictionary allows, measured
live where it does not, and a commissioning record that gates the sessions of such a drive.

Two paths, in this order of preference (CiA 301/402):

* **0x6007** (abort connection option code): the host sets the reaction to a lost heartbeat
  (quick stop by default, then 0x605A's end state).
* **The drive's own fault reaction**, where 0x6007 is missing (it is optional in CiA 402): a
  lost heartbeat is then a communication error that faults the drive, and 0x605E (fault
  reaction option code) says how it stops (0 the motor free at once, the default; 2 the
  quick-stop ramp), both ending in fault, unpowered. Such a drive runs sessions only after its
  reaction was measured (:func:`host_loss`, the ``host loss`` row of ``exotrial-rig check``)
  and the record of that run matches the drive that answers (:func:`commissioning_problem`).

The drive notices the lost host by its heartbeat consumer (0x1016, the host's heartbeat every
period) or, on a drive without one, by **life guarding** (CiA 301: 0x100C guard time, 0x100D
life time factor): the loop sends a guard request (a remote frame on 0x700 + node id) every
guard time and the drive answers with its NMT state and a toggle bit; a drive that hears no
request for its life time (guard time × factor) takes the same reaction, 0x6007's or its
fault reaction. CiA 301 guards only a node whose heartbeat is off, so 0x1017 is written 0
there; the host watches the answers instead of the drive's heartbeat. A guarded drive, like
one on its fault reaction, runs sessions only once its reaction was measured at
commissioning. Either way the objects are written and read back, and 0x1029:01 (error
behaviour: the NMT state a communication error leads to) and 0x605A where the drive has them.
A drive with neither a heartbeat consumer nor node guarding is refused: nothing would stop it
if the host died.
"""

from __future__ import annotations

import struct
import time
from contextlib import AbstractContextManager
from typing import TYPE_CHECKING, Protocol

from ..bus.can_settings import OBJECT_NAMES, CanSettings, CanSetupError
from ..bus.cia402 import cia402_state

if TYPE_CHECKING:
    import canopen
    from canopen.objectdictionary import ObjectDictionary

#: the watchdog paths (the record keeps which one a drive is on)
ABORT_OPTION, FAULT_REACTION = "0x6007", "fault reaction"
#: how the drive notices the lost host
HEARTBEAT, LIFE_GUARDING = "heartbeat consumer", "life guarding"
EMCY_HEARTBEAT = 0x8130  # CiA 301: life guard or heartbeat error
NMT_STATES = {0: "boot-up", 4: "stopped", 5: "operational", 127: "pre-operational"}


class SdoLink(Protocol):
    """What configuring the watchdog needs of the CAN rig: its settings, the drive's
    dictionary, SDO writes and reads."""

    cfg: CanSettings
    od: ObjectDictionary

    def sdo_download(self, index: int, sub: int, fmt: str, value: int) -> None: ...

    def sdo_upload(self, index: int, sub: int, fmt: str) -> int: ...


class DriveLink(SdoLink, Protocol):
    """What the host-loss check and the recovery after it need of the CAN rig
    (:class:`~.can_rig.CanRig`) beyond SDO: reading the bus, the drive's guard request, its
    state and fault."""

    dt: float
    watchdog: dict
    fault: str | None
    enabled: bool
    tau: float
    emcy_log: list[tuple[float, int]]
    drive_nmt: int | None
    guard_s: float
    node: canopen.RemoteNode

    @property
    def drive_heard_at(self) -> float:
        """The monotonic time of the drive's newest heartbeat (or guard answer)."""

    def receive(self, timeout: float) -> bool:
        """Read the bus for up to ``timeout`` s; True if a frame came."""

    def send_guard_request(self) -> None:
        """A guarded drive: one guard request (its answer carries its NMT state)."""

    def receiving_sdo(self) -> AbstractContextManager: ...

    def set_fault(self, text: str) -> None: ...

    def reset_fault(self) -> None: ...

    def start_trial(self, coupled: bool, sprint: bool) -> None: ...

    def write(self, tau: float) -> None: ...

    def advance(self) -> None: ...

    def disable(self) -> None: ...


class WatchdogRefused(RuntimeError):  # noqa: N818 (reads as the event it is)
    """The drive has no way to stop by itself when the host dies."""


def life_guarded(od) -> bool:
    """The drive notices a lost host by life guarding: no heartbeat consumer, node guarding."""
    return bool(len(od)) and 0x1016 not in od and 0x100C in od and 0x100D in od


def life_time_factor(c) -> int:
    """0x100D: the life time (guard time × factor) covers the host's heartbeat timeout."""
    return min(255, -(-c.host_heartbeat_timeout_ms // c.guard_time_ms))


def answers_lost_after_ms(watchdog: dict) -> float:
    """A guarded drive's answers missing this long is a fault (the host's side): its life
    time, and at least three guard times."""
    return max(3 * watchdog["configured"]["0x100C:00"], watchdog["timeout_ms"])


def configure(rig: SdoLink) -> dict:
    """Write the watchdog's objects by SDO (pre-operational, before the PDOs), read every one
    back, and return what is configured: ``{"path", "detection", "timeout_ms", "configured":
    {"0x1016:01": value, ...}, "needs_commissioning"}``. CanSetupError (the SDO access) or
    WatchdogRefused otherwise."""
    c, od = rig.cfg, rig.od
    has = (lambda index: index in od) if len(od) else (lambda index: True)
    guarded = life_guarded(od)
    if not has(0x1016) and not guarded:
        raise WatchdogRefused(
            f"drive {c.node_id}: its EDS ({c.eds}) has no 0x1016 (consumer heartbeat time) and "
            "no node guarding (0x100C, 0x100D): nothing would stop the drive if the host died, "
            "so it cannot run a person's trials")
    if guarded:
        factor = life_time_factor(c)
        writes = [(0x100C, 0, "<H", c.guard_time_ms), (0x100D, 0, "<B", factor)]
        timeout_ms = c.guard_time_ms * factor
    else:
        writes = [(0x1016, 1, "<I", (c.host_id << 16) | c.host_heartbeat_timeout_ms)]
        timeout_ms = c.host_heartbeat_timeout_ms
    path = ABORT_OPTION if has(0x6007) else FAULT_REACTION
    if path == ABORT_OPTION:
        writes.append((0x6007, 0, "<h", c.abort_connection_option))
    elif has(0x605E):
        writes.append((0x605E, 0, "<h", c.fault_reaction_option))
    if has(0x605A):  # the quick stop the host itself sends on every fault
        writes.append((0x605A, 0, "<h", c.quick_stop_option))
    if has(0x1029):
        writes.append((0x1029, 1, "<B", c.comm_error_behaviour))
    for index, sub, fmt, value in writes:
        rig.sdo_download(index, sub, fmt, value)
    configured = {}
    for index, sub, fmt, value in writes:
        got = rig.sdo_upload(index, sub, fmt)
        if got != value:

            raise CanSetupError(f"drive {c.node_id}: {OBJECT_NAMES.get(index, 'object')} "
                                f"(0x{index:04X}:{sub:02X}) read back as 0x{got:x}, written "
                                f"0x{value:x}; refusing to enable without it")
        configured[f"0x{index:04X}:{sub:02X}"] = value
    return {"path": path, "detection": LIFE_GUARDING if guarded else HEARTBEAT,
            "timeout_ms": timeout_ms, "configured": configured,
            "needs_commissioning": path != ABORT_OPTION or guarded}


def describe(watchdog: dict) -> str:
    """One line: how this drive stops when the host is lost."""
    if not watchdog:
        return ""
    cfg = watchdog.get("configured", {})
    if watchdog.get("detection") == LIFE_GUARDING:
        loss = (f"life guarding loss (guard {cfg.get('0x100C:00')} ms × "
                f"{cfg.get('0x100D:00')}, no heartbeat consumer)")
    else:
        loss = f"heartbeat loss (consumer {cfg.get('0x1016:01', 0) & 0xFFFF} ms)"
    if watchdog.get("path") == ABORT_OPTION:
        return f"0x6007 = {cfg.get('0x6007:00')} on {loss}" + (
            "; verified at commissioning" if watchdog.get("needs_commissioning") else "")
    reaction = cfg.get("0x605E:00")
    how = {0: "motor free at once", 2: "quick-stop ramp"}.get(reaction, "the maker's default")
    return (f"the drive's fault reaction (no 0x6007; 0x605E: {how}) on {loss}; verified at "
            "commissioning")


def host_loss(rig: DriveLink, settle_s: float = 0.05) -> dict:
    """Withhold the host (no heartbeat, RPDO or SYNC) from a drive enabled in CST at zero
    torque, and watch its frames: it must leave operation enabled and send its EMCY within
    the consumer time + the margin. Then bring it back (NMT start, fault reset). Nobody may
    be on the rig. Returns the measured row: ok, reaction_ms, emcy, state, nmt, limit_ms."""
    c = rig.cfg
    limit_ms = rig.watchdog.get("timeout_ms", c.host_heartbeat_timeout_ms) + c.host_loss_margin_ms
    out = {"ok": False, "limit_ms": limit_ms, "reaction_ms": None, "emcy": None,
           "state": "", "nmt": "", "why": ""}
    rig.start_trial(coupled=True, sprint=False)
    for _ in range(round(settle_s / rig.dt)):  # a few periods enabled, zero torque
        rig.write(0.0)
        rig.advance()
        time.sleep(rig.dt)
    if rig.fault or not rig.enabled:
        out["why"] = f"the drive could not be enabled for the check: {rig.fault or 'disabled'}"
        rig.disable()
        return out
    seen = len(rig.emcy_log)
    t0 = time.monotonic()
    watch_until = t0 + 2 * limit_ms / 1000.0  # twice the limit: a late reaction is measured
    while time.monotonic() < watch_until and len(rig.emcy_log) == seen:
        rig.receive(min(0.005, max(watch_until - time.monotonic(), 0.0)))
    if len(rig.emcy_log) > seen:
        at, code = rig.emcy_log[seen]
        out["reaction_ms"], out["emcy"] = (at - t0) * 1000.0, code
    _next_heartbeat(rig, (c.drive_heartbeat_ms * 1.5 + 20) / 1000.0)  # its NMT state now
    nmt = rig.drive_nmt
    out["nmt"] = NMT_STATES.get(nmt, str(nmt)) if nmt is not None else "None"
    sw = _statusword_by_sdo(rig)
    if sw is not None:

        out["state"], out["statusword"] = cia402_state(sw), sw
    left = out["state"] not in ("", "operation enabled")
    in_time = out["reaction_ms"] is not None and out["reaction_ms"] <= limit_ms
    out["ok"] = left and in_time
    if not out["ok"]:
        out["why"] = (f"the drive stayed '{out['state'] or 'unknown'}'" if not left else
                      "no EMCY from the drive" if out["reaction_ms"] is None else
                      f"the drive took {out['reaction_ms']:.0f} ms (limit {limit_ms:.0f})")
    recover(rig)
    return out


def _next_heartbeat(rig: DriveLink, timeout: float) -> None:
    """Read the bus until the drive's next heartbeat (its NMT state after the reaction)."""
    before, end = rig.drive_heard_at, time.monotonic() + timeout
    if rig.guard_s:  # a guarded drive answers a guard request instead
        rig.send_guard_request()
    while rig.drive_heard_at == before and time.monotonic() < end:
        rig.receive(min(0.005, max(end - time.monotonic(), 0.0)))


def _statusword_by_sdo(rig: DriveLink) -> int | None:
    """0x6041 by SDO (no SYNC: no TPDO); a drive in NMT stopped answers no SDO, so it is
    asked to enter pre-operational first."""
    from canopen.sdo.exceptions import SdoError

    if rig.drive_nmt == 4:
        rig.node.nmt.send_command(0x80)
        time.sleep(0.01)
    with rig.receiving_sdo():
        try:
            return struct.unpack("<H", rig.node.sdo.upload(0x6041, 0)[:2])[0]
        except SdoError:
            return None


def recover(rig: DriveLink) -> None:
    """After a host loss: the drive back in NMT operational and its fault reset."""
    rig.enabled, rig.tau = False, 0.0
    if rig.drive_nmt != 5:
        rig.node.nmt.send_command(0x01)
        rig.drive_nmt = None  # unknown until its next heartbeat
    if rig.fault is None:
        rig.set_fault("host loss check")  # the reset below runs the CiA 402 fault reset
    rig.reset_fault()


def commissioning_problem(record: dict | None, came_up: dict, rig_file: str,
                          record_file: str | None) -> str:
    """Why a session may not start on this drive ("" when it may): a drive on the fault
    reaction path needs a passing commissioning record of this very drive (0x1018 with its
    serial, the EDS's SHA-256, the watchdog as configured now)."""
    watchdog = came_up.get("watchdog") or {}
    if not watchdog.get("needs_commissioning"):
        return ""
    ident = came_up.get("drive_identity") or {}
    who = (f"drive serial 0x{ident['serial']:08X}" if "serial" in ident else
           f"drive 0x{ident.get('vendor_id', 0):08X}/0x{ident.get('product_code', 0):08X} "
           "(no serial in its 0x1018: the record matches any drive of this product)")
    todo = (f"run `exotrial-rig check --rig {rig_file or 'RIG'} --out DIR` with nobody on the "
            "rig, then set can.commissioned in the rig file to the record it writes")
    head = (f"{who} notices a lost host by life guarding (it has no heartbeat consumer)"
            if watchdog.get("detection") == LIFE_GUARDING else
            f"{who} stops on host loss by its own fault reaction (it has no 0x6007)")
    if record is None:
        return f"{head}, and the rig file names no commissioning record: {todo}"
    where = record_file or "the commissioning record"
    loss = next((r for r in record.get("rows", []) if r.get("name") == "host loss"), None)
    if (record.get("drive_identity") or {}) != ident:
        return f"{head}; {where} is of another drive ({record.get('drive_identity')}): {todo}"
    if (record.get("eds_sha256") or "") != ((came_up.get("eds") or {}).get("eds_sha256") or ""):
        return f"{head}; {where} was made with another EDS: {todo}"
    if (record.get("watchdog") or {}).get("configured") != watchdog.get("configured"):
        return f"{head}; {where} measured another watchdog configuration: {todo}"
    if loss is None or not loss.get("ok"):
        return f"{head}; the host-loss check in {where} did not pass: {todo}"
    return ""
