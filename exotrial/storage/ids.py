"""Subject and operator ids: one rule, checked in one place, because ids become folder names.

An id is 1-64 characters of letters, digits, ``-``, ``_`` and ``.``, starting with a letter or a
digit (so no leading dot, no hidden folder), with no ``..`` anywhere and no path separator. The
CLI, the GUI's setup dialog, resume and the session store all call :func:`check_id`; the store
also checks that the session folder it creates resolves inside the data folder.
"""

from __future__ import annotations

import re
from pathlib import Path

ID_PATTERN = re.compile(r"[A-Za-z0-9][A-Za-z0-9._-]{0,63}")
ID_RULE = ("1-64 letters, digits, '-', '_' or '.', starting with a letter or a digit, "
           "with no '..'")


class InvalidId(ValueError):  # noqa: N818 (reads as the event it is)
    """An id that cannot be used as a folder name; ``str()`` says why and what is allowed."""


def id_problem(value: str, what: str = "subject id") -> str | None:
    """None if ``value`` is a valid id, else a sentence naming the problem and the rule."""
    if not value:
        return f"{what} is empty: give {ID_RULE}"
    if not ID_PATTERN.fullmatch(value) or ".." in value:
        return f"{what} {value!r} is not allowed: use {ID_RULE}"
    return None


def check_id(value: str, what: str = "subject id") -> str:
    """Return ``value`` if it is a valid id; raise :class:`InvalidId` otherwise."""
    problem = id_problem(value, what)
    if problem:
        raise InvalidId(problem)
    return value


def inside(root: Path, folder: Path) -> bool:
    """Whether ``folder`` resolves inside ``root`` (symbolic links followed)."""
    try:
        folder.resolve().relative_to(root.resolve())
    except ValueError:
        return False
    return True
