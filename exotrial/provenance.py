"""Which exotrial ran, built from which commit, installed from where, on which libraries.

The version is the installed distribution's (``pyproject.toml`` is its one source, read through
``importlib.metadata``). The commit and whether the tree had uncommitted changes are stamped at
build time (``build_support/exotrial_backend.py`` writes ``exotrial/_build_info.json`` into
every wheel, sdist and editable install). An editable install runs its checkout's code as it is
now, so for it the checkout named in the install's own record (``direct_url.json``) is asked
instead; a wheel is never judged by whatever git repository it happens to run inside.
"""

from __future__ import annotations

import argparse
import json
import subprocess
from functools import cache
from importlib import metadata
from pathlib import Path

#: the libraries whose versions change what a session computes or how it talks to the rig
LIBRARIES = ("numba", "numpy", "scipy", "canopen", "python-can", "PySide6-Essentials", "h5py",
             "pydantic", "pyqtgraph")
PACKAGE_DIR = Path(__file__).resolve().parent


@cache
def version() -> str:
    dist = _installed()
    return dist.version if dist is not None else "0+unknown"  # a source tree, not installed


def _installed() -> metadata.Distribution | None:
    """The installed distribution (an installer's record: not the ``exotrial.egg-info`` an
    in-tree build leaves in a checkout, which shadows it when the checkout is the cwd)."""
    dists = list(metadata.distributions(name="exotrial"))
    return next((d for d in dists if d.read_text("INSTALLER") is not None),
                dists[0] if dists else None)


def _installed_from() -> dict:
    """How this exotrial was installed (PEP 610's direct_url.json), where it is imported from."""
    out = {"imported_from": str(PACKAGE_DIR)}
    dist = _installed()
    if dist is None:
        return {**out, "install": "not installed (a source tree on sys.path)"}
    text = dist.read_text("direct_url.json")
    direct = json.loads(text) if text else {}
    editable = bool(direct.get("dir_info", {}).get("editable"))
    url = direct.get("url", "")
    out["install"] = ("editable" if editable else "from " + url if url else "from an index")
    if editable and url.startswith("file://"):
        out["checkout"] = url[len("file://"):]
    return out


def _git(folder: str, *args: str) -> str | None:
    try:
        r = subprocess.run(["git", *args], capture_output=True, text=True, timeout=5, cwd=folder)
    except (OSError, subprocess.SubprocessError):
        return None
    return r.stdout.strip() if r.returncode == 0 else None


def _commit(installed: dict) -> dict:
    """The editable checkout's commit now, else the build stamp's."""
    checkout = installed.get("checkout")
    if checkout:
        top = _git(checkout, "rev-parse", "--show-toplevel")
        if top and Path(top).resolve() == Path(checkout).resolve():
            dirty = _git(checkout, "status", "--porcelain", "--untracked-files=no")
            return {"commit": _git(checkout, "rev-parse", "HEAD") or "unknown",
                    "dirty": bool(dirty), "commit_from": f"the editable checkout {checkout}"}
    stamp = PACKAGE_DIR / "_build_info.json"
    if stamp.is_file():
        info = json.loads(stamp.read_text(encoding="utf-8"))
        return {"commit": info.get("commit", "unknown"), "dirty": info.get("dirty"),
                "commit_from": f"the build stamp ({info.get('how')}, {info.get('built_at')})"}
    return {"commit": "unknown", "dirty": None, "commit_from": "no build stamp"}


@cache
def software() -> dict:
    """The whole record, for the session manifest (computed once a process)."""
    installed = _installed_from()
    libs: dict[str, str | None] = {}
    for name in LIBRARIES:
        try:
            libs[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            libs[name] = None
    return {"version": version(), **_commit(installed), **installed, "libraries": libs}


def version_line() -> str:
    """``exotrial 0.1.0 (commit 90b1833, dirty; editable /work/main)``, for ``--version``."""
    s = software()
    commit = s["commit"][:12] + (", with uncommitted changes" if s["dirty"] else "")
    return f"exotrial {s['version']} (commit {commit}; {s['install']}, {s['imported_from']})"


class _Version(argparse.Action):
    """``--version``: which exotrial, built from which commit, installed from where (worked
    out only when asked: it may ask git)."""

    def __init__(self, option_strings, dest, **kwargs):
        super().__init__(option_strings, dest, nargs=0, default=argparse.SUPPRESS,
                         help="print exotrial's version, commit and install, and exit")

    def __call__(self, parser, namespace, values, option_string=None):
        print(version_line())
        parser.exit()


def add_version(ap: argparse.ArgumentParser) -> argparse.ArgumentParser:
    ap.add_argument("--version", action=_Version)
    return ap
