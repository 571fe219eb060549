"""Progress for the command-line tools: a tqdm bar (rate, ETA) in a terminal; one plain line per
step when the output is a file or a pipe (a log must not fill with carriage-return frames)."""

from __future__ import annotations

import sys
from typing import TextIO

from tqdm import tqdm


class Progress:
    """``step(line)`` once per finished item (trial, subject)."""

    def __init__(self, total: int, unit: str, label: str = "", stream: TextIO | None = None):
        self.stream = stream or sys.stdout
        self.bar = (tqdm(total=total, unit=unit, desc=label.strip() or None, file=self.stream,
                         dynamic_ncols=True) if self.stream.isatty() else None)

    def step(self, line: str = "") -> None:
        if self.bar is not None:
            if line:
                self.bar.write(line, file=self.stream)
            self.bar.update(1)
        elif line:
            print(line, file=self.stream, flush=True)

    def note(self, line: str) -> None:
        """A line that is not a step (a fault, the calibrated I_c)."""
        if self.bar is not None:
            self.bar.write(line, file=self.stream)
        else:
            print(line, file=self.stream, flush=True)

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()
