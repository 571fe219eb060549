"""`exotrial-analyze`: the paper's measures and statistics (not built yet)."""

from __future__ import annotations

import sys

from ._common import not_implemented


def main(argv: list[str] | None = None) -> int:
    return not_implemented("exotrial-analyze", "analysis is issue #7")


if __name__ == "__main__":
    sys.exit(main())
