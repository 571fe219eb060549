"""The build backend: setuptools', after stamping which commit is being built.

Before a wheel, an sdist or an editable install is built, ``exotrial/_build_info.json`` records
the git commit of the source tree and whether it had uncommitted changes (tracked files only),
so an installed exotrial reports the code it was built from, wherever it runs (a wheel in a
study's own git repository included), without asking git at run time. Built from an sdist (no
git), the stamp the sdist carries is kept.
"""

from __future__ import annotations

import datetime as _dt
import json
import subprocess
from pathlib import Path

from setuptools import build_meta as _orig
from setuptools.build_meta import *  # noqa: F403 - the PEP 517/660 hooks, re-exported

STAMP = Path(__file__).resolve().parent.parent / "exotrial" / "_build_info.json"


def _git(*args: str) -> str | None:
    try:
        out = subprocess.run(["git", *args], capture_output=True, text=True, timeout=10,
                             cwd=STAMP.parent.parent)
    except (OSError, subprocess.SubprocessError):
        return None
    return out.stdout if out.returncode == 0 else None


def stamp() -> None:
    """Write the stamp from git; keep an existing one where there is no git checkout."""
    top = _git("rev-parse", "--show-toplevel")
    if top is None or Path(top.strip()).resolve() != STAMP.parent.parent.resolve():
        if STAMP.exists():
            return
        info = {"commit": "unknown", "dirty": None, "how": "no git checkout at build time"}
    else:
        status = _git("status", "--porcelain", "--untracked-files=no") or ""
        info = {"commit": (_git("rev-parse", "HEAD") or "unknown").strip(),
                "dirty": bool(status.strip()), "how": "git at build time"}
    info["built_at"] = _dt.datetime.now().astimezone().isoformat(timespec="seconds")
    STAMP.write_text(json.dumps(info, indent=2) + "\n", encoding="utf-8")


def build_wheel(wheel_directory, config_settings=None, metadata_directory=None):
    stamp()
    return _orig.build_wheel(wheel_directory, config_settings, metadata_directory)


def build_sdist(sdist_directory, config_settings=None):
    stamp()
    return _orig.build_sdist(sdist_directory, config_settings)


def build_editable(wheel_directory, config_settings=None, metadata_directory=None):
    stamp()
    return _orig.build_editable(wheel_directory, config_settings, metadata_directory)
