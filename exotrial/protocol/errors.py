"""Errors a researcher can fix without reading code.

One exception type, :class:`ProtocolError`, carries a list of :class:`Problem` records, each naming
the file, line, column, field path, what was expected, what was found and, where one exists, a
hint. Rig files reuse the same types (``exotrial.device.rigfile``).
"""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class Problem:
    """One thing wrong with an input file, located as precisely as the file allows."""

    file: str
    line: int | None  # 1-based
    column: int | None  # 1-based
    path: str  # dotted field path, e.g. "blocks[3].catch[0].trial"
    message: str
    expected: str = ""
    found: str = ""
    hint: str = ""

    def __str__(self) -> str:
        where = self.file
        if self.line is not None:
            where += f":{self.line}"
            if self.column is not None:
                where += f":{self.column}"
        text = f"{where}: {self.path + ': ' if self.path else ''}{self.message}"
        if self.expected:
            text += f" (expected {self.expected}"
            text += f", found {self.found})" if self.found else ")"
        if self.hint:
            text += f" — {self.hint}"
        return text


class ProtocolError(ValueError):
    """Raised when a protocol (or rig) file cannot be used; ``problems`` lists every problem."""

    def __init__(self, problems: list[Problem]):
        self.problems = list(problems)
        super().__init__("\n".join(str(p) for p in self.problems))
