"""Lab Streaming Layer: exotrial's channels and markers out, the lab's EMG and motion capture
in, from the session side only (the device worker never imports pylsl). docs/lsl.md.

Importing any of it settles liblsl's configuration first (:mod:`.config`): the lab's own, or
liblsl's defaults logging only warnings and errors."""

from .config import use_lab_config_or_quiet_defaults

use_lab_config_or_quiet_defaults()
