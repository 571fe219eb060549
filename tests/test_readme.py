"""The README's promises: two commands, the test command CI runs; and the protocol page's: a
reference entry for every field."""

import re

from exotrial.protocol.loader import model_vocabulary
from exotrial.protocol.models import Protocol
from tests.conftest import ROOT

README = (ROOT / "README.md").read_text()


def quick_start_commands() -> list[str]:
    section = README.split("## Quick start", 1)[1].split("\n## ", 1)[0]
    return re.findall(r"```bash\n(.+?)\n```", section)


def test_quick_start_is_two_commands():
    cmds = quick_start_commands()
    assert len(cmds) == 2 and all("\n" not in c for c in cmds)
    assert "pytest" in cmds[1]


def test_ci_runs_the_readme_test_command_verbatim():
    ci = (ROOT / ".ci" / "run").read_text().splitlines()
    assert quick_start_commands()[1] in ci


def test_every_protocol_field_is_documented():
    page = (ROOT / "docs" / "protocols.md").read_text()
    missing = [n for n in model_vocabulary(Protocol) if f"`{n}`" not in page]
    assert not missing, f"docs/protocols.md lacks: {missing}"
