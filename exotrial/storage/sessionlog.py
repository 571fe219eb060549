"""Reading a session's log (``session.log.jsonl``, written by :mod:`exotrial.session.log`)."""

from __future__ import annotations

import json
from pathlib import Path

LOG_FILE = "session.log.jsonl"


def read_log(folder: Path) -> list[dict]:
    """The log's records, oldest first; a last line cut by a crash is left out."""
    path = Path(folder) / LOG_FILE
    if not path.is_file():
        return []
    out = []
    for line in path.read_text(encoding="utf-8", errors="replace").splitlines():
        try:
            out.append(json.loads(line))
        except json.JSONDecodeError:
            continue
    return out
