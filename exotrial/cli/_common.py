"""Small helpers shared by the command-line entry points."""

from __future__ import annotations

import sys

EXIT_OK, EXIT_INVALID, EXIT_USAGE = 0, 1, 2


def not_implemented(command: str, issue: str) -> int:
    """Say honestly that a command is not built yet (exit 2), never fake success."""
    print(f"{command}: not implemented yet ({issue}).", file=sys.stderr)
    return EXIT_USAGE
