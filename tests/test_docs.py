"""The documentation stays true: every page is in the site's navigation, the site builds
strictly (no broken link), every command it names takes the options it shows, and every
Python example runs (the data page's: tests/test_export.py)."""

from __future__ import annotations

import functools
import re
import subprocess
import sys
import tomllib
from pathlib import Path

import pytest

from tests.conftest import ROOT

PAGES = sorted((ROOT / "docs").glob("*.md"))
TEXTS = {p.name: p.read_text() for p in [ROOT / "README.md", *PAGES]}
BIN = Path(sys.executable).parent
SUBCOMMANDS = {"exotrial-rig": ("check", "identify")}
SCRIPTS = set(tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]["scripts"])


def test_the_docs_name_every_command():
    named = {cmd for cmd, _ in _commands()}
    assert named == SCRIPTS, SCRIPTS - named


def test_every_page_is_in_the_navigation_and_every_readme_link_resolves():
    nav = (ROOT / "mkdocs.yml").read_text()
    assert {p.name for p in PAGES} == set(re.findall(r": (\w+\.md)$", nav, re.M))
    for link in re.findall(r"\]\((docs/[\w.]+)\)", TEXTS["README.md"]):
        assert (ROOT / link).exists(), link


def test_the_site_builds_strictly(tmp_path):
    mkdocs = BIN / "mkdocs"
    if not mkdocs.exists():
        pytest.skip("mkdocs not installed (pip install -e '.[docs]')")
    run = subprocess.run([str(mkdocs), "build", "--strict", "-q", "-d", str(tmp_path / "site")],
                         cwd=ROOT, capture_output=True, text=True, timeout=300,
                         env={"NO_MKDOCS_2_WARNING": "1", "PATH": str(BIN)})
    assert run.returncode == 0, run.stderr
    assert (tmp_path / "site" / "rigs" / "index.html").exists()


def _commands() -> dict[tuple[str, str], set[str]]:
    """Each command (and subcommand) the docs name in code, with the options shown with it."""
    found: dict[tuple[str, str], set[str]] = {}
    for text in TEXTS.values():
        for span in re.findall(r"`(exotrial-[a-z]+[^`]*)`", text):
            if "<" in span:  # a placeholder for any command
                continue
            for part in span.split(" / "):  # two forms in one table cell
                words = part.split()
                cmd = words[0]
                if cmd not in SCRIPTS:  # a file name (exotrial-sim-drive.eds), not a command
                    continue
                sub = words[1] if len(words) > 1 and words[1] in SUBCOMMANDS.get(cmd, ()) else ""
                found.setdefault((cmd, sub), set()).update(re.findall(r"--[a-z][a-z0-9-]*", part))
    return found


@functools.cache
def _help(cmd: str, sub: str) -> str:
    run = subprocess.run([str(BIN / cmd), *([sub] if sub else []), "--help"],
                         capture_output=True, text=True, timeout=120)
    assert run.returncode == 0, f"{cmd} {sub} --help: {run.stderr}"
    return run.stdout


@pytest.mark.parametrize("cmd, sub", sorted(_commands()), ids=lambda v: v or "-")
def test_every_command_in_the_docs_takes_the_options_shown(cmd, sub):
    options = _commands()[(cmd, sub)]
    text = _help(cmd, sub)
    missing = sorted(o for o in options if o not in text)
    assert not missing, f"{cmd} {sub} does not take {missing}"
