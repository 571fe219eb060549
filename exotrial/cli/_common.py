"""Small helpers shared by the command-line entry points."""

from __future__ import annotations

#: 0 done, 1 invalid input (protocol, rig file, id, data), 2 usage, 3 a session that did not
#: finish (it is kept and resumable)
EXIT_OK, EXIT_INVALID, EXIT_USAGE, EXIT_UNFINISHED = 0, 1, 2, 3


