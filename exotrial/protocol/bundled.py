"""The protocols and rig files that ship inside the package, found by name from any folder.

They live in ``exotrial/bundled/{protocols,rigs}`` (package data, read through
:mod:`importlib.resources`), so every default works from any working folder and from a
non-editable install; a clone of the repository also shows them as ``protocols/`` and
``rigs/`` (links). Researchers edit copies: ``exotrial-init DIR`` writes them into a study folder.

A command-line value is a path if that file exists, else the name of a bundled file (``demo``,
``demo.yaml``, ``sim``, ``can-sim``). Installs from a zip archive are not supported: the files
must be on disk for editors and for the session manifest's file names.
"""

from __future__ import annotations

from importlib.resources import files
from pathlib import Path

KINDS = ("protocols", "rigs")


def bundled_dir(kind: str) -> Path:
    """The folder of the bundled protocols or rig files."""
    if kind not in KINDS:
        raise ValueError(f"kind must be one of {KINDS}, not {kind!r}")
    return Path(str(files("exotrial") / "bundled" / kind))


def bundled_names(kind: str) -> list[str]:
    """Names (without .yaml) of the bundled files of ``kind``."""
    return sorted(p.stem for p in bundled_dir(kind).glob("*.yaml"))


def resolve(kind: str, value: str | Path) -> Path:
    """An existing file ``value``, else the bundled file its bare name names, else ``value``
    unchanged (the loader then says it cannot open it, and lists what is bundled)."""
    path = Path(value)
    if path.is_file():
        return path
    name = path.name if path.suffix == ".yaml" else f"{path.name}.yaml"
    candidate = bundled_dir(kind) / name
    if str(value) == path.name and candidate.is_file():  # a bare name, not a missing path
        return candidate
    return path
