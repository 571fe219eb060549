"""`exotrial-gui`: the operator window and the subject display (see exotrial.gui.app)."""

from __future__ import annotations

import sys


def main(argv: list[str] | None = None) -> int:
    from ..device.start import start_early

    start_early()  # the workers' forkserver loads while Qt and the session are imported
    from ..gui.app import main as gui_main

    return gui_main(argv)


if __name__ == "__main__":
    sys.exit(main())
