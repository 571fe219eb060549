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
SUBCOMMANDS = {"exotrial-rig": ("check", "identify", "safety-report")}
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



#: what exotrial-run needs one of to do anything (its usage error names them)
RUN_MODES = ("--protocol", "--resume", "--check", "--schema", "--help", "--version")


def test_every_exotrial_run_command_in_the_docs_says_what_to_run():
    """A command a reader copies runs: `exotrial-run --rig sim-emg`, shown as the EMG demo,
    was refused for want of --protocol. Fragments (`exotrial-run --realtime ...`) excepted."""
    spans = {span for text in TEXTS.values()
             for span in re.findall(r"`(exotrial-run [^`]*)`", text) if " ..." not in span}
    assert spans, "no exotrial-run command found in the docs"
    lacking = sorted(s for s in spans if not any(m in s.split() for m in RUN_MODES))
    assert not lacking, f"documented without what to run: {lacking}"

def test_the_field_tables_are_the_models():
    """docs/protocols.md's and docs/rigs.md's field tables are what the models generate (a
    field added, renamed or given another default fails here until the page is rewritten
    with `python -m exotrial.cli.reference docs/protocols.md docs/rigs.md`)."""
    from exotrial.cli.reference import fill

    for page in ("protocols.md", "rigs.md"):
        text = TEXTS[page]
        assert "<!-- fields: " in text, page
        assert fill(text) == text, f"docs/{page}: run python -m exotrial.cli.reference"


def _blocks(page: str) -> dict[str, str]:
    """The code blocks a page marks ``<!-- example: NAME -->`` / ``<!-- output: NAME -->``."""
    found = re.findall(r"<!-- (example|output): ([\w.-]+) -->\n```\w*\n(.*?)```",
                       TEXTS[page], re.S)
    return {f"{kind} {name}": body for kind, name, body in found}


def test_the_worked_protocol_example_checks_as_the_page_shows(tmp_path):
    """The protocol page's worked example, written out and checked with `exotrial-run
    --check` from its folder: the schedule printed is the page's, and so is the error of the
    mistyped catch trial (exit codes 0 and 1)."""
    blocks = _blocks("protocols.md")
    example = blocks["example pilot.yaml"]
    (tmp_path / "pilot.yaml").write_text(example)
    (tmp_path / "pilot-7.yaml").write_text(example.replace("trial: 6}", "trial: 7}"))
    for name, code in (("pilot.yaml", 0), ("pilot-7.yaml", 1)):
        run = subprocess.run([str(BIN / "exotrial-run"), "--check", name], cwd=tmp_path,
                             capture_output=True, text=True, timeout=120)
        assert run.returncode == code, run.stderr
        assert run.stdout == blocks[f"output {name}"], run.stdout


def test_no_page_points_into_a_folder_a_users_clone_lacks():
    """The paper is cited (authors, title, journal, DOI), never as a path beside the
    checkout that only the developers have."""
    for name, text in TEXTS.items():
        assert "../shared" not in text and "shared/paper" not in text, name
    assert "10.1109/TNSRE.2011.2176960" in TEXTS["README.md"]
    assert "shared" not in (ROOT / "exotrial" / "__init__.py").read_text()


def test_the_sites_front_page_has_the_readmes_quick_start_and_commands():
    """The built site has no README: its front page carries the README's quick start and
    commands table, word for word (links made relative to docs/)."""
    def section(text: str, name: str) -> str:
        return text.split(f"## {name}\n", 1)[1].split("\n## ", 1)[0]

    for name in ("Quick start", "Commands"):
        assert section(TEXTS["index.md"], name) == section(TEXTS["README.md"], name).replace(
            "(docs/", "("), name
