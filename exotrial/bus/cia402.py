"""CiA 402's statusword and controlword, in one place for the host and the simulated drive.

The host (device/can_rig.py) sends controlwords and reads states from statuswords; the
simulated drive (sim/can_drive.py) runs the state machine and reports its state with the
same statusword bits, so the two can never disagree about what a bit pattern means.
"""

from __future__ import annotations

#: controlwords (CiA 402-2, table "command coding"): the low bits each transition needs
CW_DISABLE_VOLTAGE, CW_SHUTDOWN, CW_SWITCH_ON, CW_ENABLE = 0x00, 0x06, 0x07, 0x0F
CW_QUICK_STOP, CW_FAULT_RESET = 0x02, 0x80
SW_FAULT = 0x0008  # statusword bit 3
CST_MODE = 10  # cyclic synchronous torque
#: 0x6502 bit of each mode of operation: PP, PV, TQ, HM, IP, CSP, CSV, CST
MODE_BITS = {1: 0, 3: 2, 4: 3, 6: 5, 7: 6, 8: 7, 9: 8, 10: 9}
CST_SUPPORTED = 1 << MODE_BITS[CST_MODE]

#: (mask, value, state): the statusword bits 0-3, 5, 6 of each state (CiA 402-2)
STATES = ((0x4F, 0x00, "not ready to switch on"), (0x4F, 0x40, "switch on disabled"),
          (0x6F, 0x21, "ready to switch on"), (0x6F, 0x23, "switched on"),
          (0x6F, 0x27, "operation enabled"), (0x6F, 0x07, "quick stop active"),
          (0x4F, 0x0F, "fault reaction active"), (0x4F, 0x08, "fault"))
#: the statusword a drive in each state reports (the table's value bits)
STATUSWORD = {name: value for _, value, name in STATES}


def cia402_state(statusword: int) -> str:
    """The CiA 402 state the statusword shows."""
    for mask, value, name in STATES:
        if statusword & mask == value:
            return name
    return f"unknown (0x{statusword:04x})"


def transition(state: str, controlword: int) -> str:
    """The state a controlword leads to from ``state`` (CiA 402-2 transitions 2-12, 15, 16);
    a quick stop leads to 'quick stop active', where the drive's 0x605A decides what next.
    Anything else is no transition: e.g. 'enable operation' while switch on disabled leaves
    the drive off, however long the host sends it."""
    cw = controlword
    if state == "fault":
        return "switch on disabled" if cw & CW_FAULT_RESET else "fault"  # 15
    if cw & 0x02 == 0:  # disable voltage: 7, 9, 10, 12
        return "switch on disabled"
    if cw & 0x06 == 0x02:  # quick stop: 7, 10, 11
        return "quick stop active" if state != "switch on disabled" else state
    if cw & 0x07 == 0x06:  # shutdown: 2, 6, 8
        return "ready to switch on"
    if cw & 0x0F == 0x07 and state in ("ready to switch on", "operation enabled"):  # 3, 5
        return "switched on"
    if cw & 0x0F == 0x0F and state in ("ready to switch on", "switched on",
                                       "quick stop active"):
        return "operation enabled"  # 4 (3 + 4 from ready to switch on), 16
    return state
