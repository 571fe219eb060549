"""A rig that never came up, said in one line an operator can act on.

The worker opens the backend (for CAN: the interface, then the drive's start-up); whatever
fails there (the interface missing or down, the drive silent, a start-up refusal) reaches the
session side as :class:`RigUnreachable` with one sentence naming the rig file, what failed and
what to check, never a traceback.
"""

from __future__ import annotations

import errno

from ..bus.can_settings import CanSettings

#: errno of a CAN socket that cannot be opened, and what to check for it
_OS_HINTS = {
    errno.ENODEV: "no such CAN interface: check the adapter is plugged in and named in "
                  "`ip link show`",
    errno.EAFNOSUPPORT: "this machine has no SocketCAN (the kernel's can modules are not "
                        "loaded, or this is not Linux): check `lsmod | grep can`",
    errno.ENETDOWN: "the interface is down: `sudo ip link set {channel} up type can bitrate "
                    "{bitrate}`",
    errno.ENXIO: "no such CAN interface: check the adapter is plugged in",
}


class RigUnreachable(RuntimeError):  # noqa: N818 (reads as the event it is)
    """The rig could not be brought up; the message is one line for the operator."""


def rig_error(rig_file: str, can: CanSettings | None, exc: BaseException) -> str:
    """One line for a failure to open the rig: which rig file, what failed, what to check."""
    where = f"rig {rig_file}" if rig_file else "rig"
    can = can or CanSettings()
    channel, bitrate, node = can.channel, can.bitrate, can.node_id
    text = " ".join(str(exc).split()) or type(exc).__name__
    if isinstance(exc, OSError) and exc.errno in _OS_HINTS:
        hint = _OS_HINTS[exc.errno].format(channel=channel, bitrate=bitrate)
        return f"{where}: CAN interface {can.interface}:{channel} cannot " \
               f"be opened ({exc.strerror}); {hint}"
    if "No SDO response" in text:
        return (f"{where}: {text}; the drive does not answer: check it is powered, its node "
                f"id is {node} and the bus runs at {bitrate} bit/s with termination")
    if type(exc).__name__ == "CanSetupError":
        return f"{where}: {text}"
    return f"{where}: could not be opened: {type(exc).__name__}: {text}"
