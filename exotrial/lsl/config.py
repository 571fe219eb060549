"""Which liblsl configuration a session's LSL runs with: the lab's own where it has one, else
liblsl's defaults, logging only warnings and errors (``quiet.cfg``).

liblsl reads the file ``LSLAPICFG`` names, else ``lsl_api.cfg`` in the working folder,
``~/lsl_api/lsl_api.cfg`` or ``/etc/lsl_api/lsl_api.cfg`` (liblsl's documentation, "Network
Connectivity"). With none, it logs at INFO to stderr: each process that loads it (the session,
the simulated amplifier) printed two lines of its start-up into ``exotrial-run``'s output.
Set before pylsl is imported; every process the session starts inherits it."""

from __future__ import annotations

import os
from pathlib import Path

QUIET = Path(__file__).with_name("quiet.cfg")


def lab_config() -> Path | None:
    """The configuration file liblsl would read, in its own order of search; None: none."""
    named = os.environ.get("LSLAPICFG")
    if named:
        return Path(named)
    for place in (Path.cwd() / "lsl_api.cfg", Path.home() / "lsl_api" / "lsl_api.cfg",
                  Path("/etc/lsl_api/lsl_api.cfg")):
        if place.is_file():
            return place
    return None


def use_lab_config_or_quiet_defaults() -> Path:
    """Leave the lab's configuration in force; without one, point liblsl at ``quiet.cfg``.
    Returns the file liblsl will read."""
    found = lab_config()
    if found is None:
        os.environ["LSLAPICFG"] = str(QUIET)
        found = QUIET
    return found
