"""`exotrial-gui`: the operator window (not built yet)."""

from __future__ import annotations

import sys

from ._common import not_implemented


def main(argv: list[str] | None = None) -> int:
    return not_implemented("exotrial-gui", "the operator window is issue #6")


if __name__ == "__main__":
    sys.exit(main())
