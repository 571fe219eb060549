"""Enabling the drive for a trial and clearing its faults: the CiA 402 side of
:class:`~exotrial.device.can_rig.CanRig` (every sensor present first, each transition
awaited, a fault reset as CiA 402 describes it)."""

from __future__ import annotations

import time

from ..bus.can_settings import PRESENCE_SHARE, STATE_TIMEOUT_S
from ..bus.cia402 import (
    CW_ENABLE,
    CW_FAULT_RESET,
    CW_SHUTDOWN,
    CW_SWITCH_ON,
    SW_FAULT,
    cia402_state,
)
from .can_parts import CanParts


class CanEnable(CanParts):
    """Trials' start and fault reset (a mixin of CanRig: its bus cycle and its hub)."""

    def start_trial(self, coupled: bool, sprint: bool) -> None:
        """Coupled: shutdown -> switch on -> enable. UNCOUPLED: the drive stays disabled."""
        self.coupled, self.tau, self._imu_theta = coupled, 0.0, 0.0
        if self.simulation is not None:
            self.simulation.start_trial(coupled, sprint)
        if self.fault or not self._sensors_present(coupled):
            return
        steps = ((CW_SHUTDOWN, "ready to switch on"), (CW_SWITCH_ON, "switched on"),
                 (CW_ENABLE, "operation enabled"))
        for cw, state in steps if coupled else steps[:1]:
            if not self._reach(cw, state):
                return
        self.enabled = coupled

    def _sensors_present(self, coupled: bool) -> bool:
        """Before a trial (drive still off): every sensor it needs delivers samples at its
        rate for ``presence_ms``; otherwise a fault naming the missing ones (the trial
        refuses). In real time the cycles are paced at the period (``_cycle_at_rest``): a
        sensor on its own clock (an MTi, a CAN IMU at 100 Hz) sends by the wall clock, and
        SYNCs answered back to back would pass ``presence_ms`` worth of them in a fraction of
        it."""
        c, hub = self.cfg, self.hub
        cycles = max(1, round(c.presence_ms / 1000.0 / self.dt))
        before = dict(hub.samples)
        for _ in range(cycles):
            self._cycle_at_rest(CW_SHUTDOWN)
        got = {g: hub.samples[g] - before[g] for g in before}
        want = {"torque": cycles, "imu": cycles * self.dt * self.imu_rate_hz}
        needed = ("torque", "imu") if coupled else ("imu",)
        missing = [f"{g} ({self._feeds(g)}: {got[g]} of ~{want[g]:.0f} samples in "
                   f"{c.presence_ms:.0f} ms)" for g in needed if got[g] < PRESENCE_SHARE * want[g]]
        if missing:
            why = {k: v for k, v in hub.rejected.items()}
            self.set_fault("sensors missing before enabling: " + ", ".join(missing)
                            + "; check their power, cables and the rig file's sensors"
                            + (f" (rejected: {why})" if why else ""))
        return not missing

    def _feeds(self, group: str) -> str:
        return "; ".join(self.plan.channels[q].where for q in self.plan.groups[group])

    def _cycle_at_rest(self, controlword: int) -> bool:
        """One bus cycle at zero torque outside the trial loop (controlword, SYNC, the host's
        heartbeat; the SYNC's answer); False when the drive's TPDO for it has not come. In
        real time paced at the period as the loop is: the drive was told the SYNC's period
        (0x1006, 0x60C2) and a sensor on its own clock sends by the wall clock, so SYNCs back
        to back would run faster than either."""
        start = time.perf_counter()
        self._send_cyclic(controlword, 0)
        fresh = self._wait_reply()
        if not self.simulated_time and (rest := start + self.dt - time.perf_counter()) > 0:
            time.sleep(rest)
        return fresh

    def _reach(self, controlword: int, state: str, timeout: float = STATE_TIMEOUT_S) -> bool:
        """Send ``controlword`` (zero torque) each cycle until the statusword shows ``state``;
        a timeout is a fault naming the state the drive is in instead."""
        deadline = time.monotonic() + timeout
        while self.fault is None:
            self._cycle_at_rest(controlword)
            if cia402_state(self.statusword) == state:
                return True
            if time.monotonic() > deadline:
                self.set_fault(f"drive did not reach '{state}' within {timeout * 1000:.0f} ms "
                                f"(it shows '{cia402_state(self.statusword)}', statusword "
                                f"0x{self.statusword:04x})")
        return False

    def reset_fault(self, timeout: float = 0.5) -> None:
        """CiA 402 fault reset (a rising edge of controlword bit 7), then wait for the fault
        bit to clear; ``fault`` stays set, with the statusword, if it does not."""
        if self.fault is None:
            return
        self.fault, self._lost, self._resetting = None, 0, True
        with self._owed_lock:  # a fresh start: answers lost before the fault are not owed
            self._owed = 0
        self._drive_hb = time.monotonic()  # a fresh window to hear the drive's heartbeat
        self._node_hb = dict.fromkeys(self._node_hb, self._drive_hb)
        try:
            # NMT start: a lost host may have left it pre-operational or stopped (0x1029);
            # to a drive already operational it changes nothing (CiA 301)
            self.node.nmt.send_command(0x01)
            for node in self.sensor_nodes.values():
                node.nmt.send_command(0x01)
            self.drive_nmt = None  # unknown until its next heartbeat
            self._cycle_at_rest(0x0000)  # bit 7 low, then high: the rising edge
            deadline = time.monotonic() + timeout
            while time.monotonic() < deadline:
                fresh = self._cycle_at_rest(CW_FAULT_RESET)  # this SYNC's statusword
                if fresh and not self.statusword & SW_FAULT and self.fault is None:
                    return
        finally:
            self._resetting = False
        self.set_fault(f"drive still in fault after a fault reset "
                        f"(statusword 0x{self.statusword:04x})")

