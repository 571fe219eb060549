"""What docs/architecture.md claims of the code's seams, checked against the code: argument
counts and function sizes, the rigs reached only through what they declare, no per-tick
interface indexed by a bare integer or read through a slice of a layout, the sample row's
order pinned, the real tick free of the simulation."""

from __future__ import annotations

import ast
import re

import pytest

from tests.conftest import ROOT

PKG = ROOT / "exotrial"


def _functions(*folders: str):
    for folder in folders:
        for path in sorted((PKG / folder).rglob("*.py")):
            for node in ast.walk(ast.parse(path.read_text("utf-8"))):
                if isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef):
                    yield path.relative_to(ROOT), node


def _arguments(fn: ast.FunctionDef | ast.AsyncFunctionDef) -> int:
    a = fn.args
    n = len(a.posonlyargs) + len(a.args) + len(a.kwonlyargs) + bool(a.vararg) + bool(a.kwarg)
    return n - bool(a.args and a.args[0].arg in ("self", "cls"))


def test_no_function_of_the_kernel_the_controller_or_the_simulation_takes_more_than_8():
    wide = [f"{p}:{fn.lineno} {fn.name} ({_arguments(fn)})"
            for p, fn in _functions("kernel", "control", "sim") if _arguments(fn) > 8]
    assert not wide, wide


def test_no_function_of_the_session_the_device_or_the_kernel_is_over_60_lines():
    long = [f"{p}:{fn.lineno} {fn.name} ({fn.end_lineno - fn.lineno + 1})"
            for p, fn in _functions("session", "device", "kernel")
            if fn.end_lineno - fn.lineno + 1 > 60]
    assert not long, long


@pytest.mark.parametrize("module", ["session/runner.py", "device/worker.py"])
def test_the_runner_and_the_worker_are_under_500_lines(module):
    assert len((PKG / module).read_text("utf-8").splitlines()) < 500


def test_rigs_are_reached_through_what_they_declare():
    """No rig member looked up by name, no wrapper that forwards anything, no cast of a rig,
    and the watchdog code uses no other object's private member."""
    device = {p: p.read_text("utf-8") for p in (PKG / "device").rglob("*.py")
              if p.name != "rigfile.py"}  # a rig *file*'s fields, not a rig's members
    by_name = [f"{p.name}: {m.group(0)}" for p, text in device.items()
               for m in re.finditer(r"(getattr|setattr|hasattr)\(\s*(self\.)?(rig|inner)\b",
                                    text)]
    assert not by_name, by_name
    assert "__getattr__" not in device[PKG / "device/backend.py"]
    assert not [p.name for p, text in device.items() if re.search(r"cast\(\"\w*Rig\"", text)]
    watchdog = device[PKG / "device/drive_watchdog.py"]
    assert not re.findall(r"\brig\._\w+", watchdog)
    assert not re.findall(r"_write|_read|_receive", watchdog)
    assert "__getattr__" not in (PKG / "device/rigfile.py").read_text("utf-8")


TICK_MODULES = ["kernel/tick.py", "kernel/checks.py", "kernel/schedule.py", "sim/loop.py",
                "sim/rig.py", "sim/plant.py", "sim/subject.py", "sim/noise.py",
                "control/controller.py", "control/admittance.py", "taskmath.py",
                "device/trial.py", "device/sensors/step.py"]


@pytest.mark.parametrize("module", TICK_MODULES)
def test_no_per_tick_interface_is_indexed_by_a_bare_integer_or_a_layout_slice(module):
    """``row[Ch.theta]``, never ``row[1]``; a layout's members are listed, never sliced (no
    member's position carries meaning)."""
    text = (PKG / module).read_text("utf-8")
    code = "\n".join(line.split("#")[0] for line in text.splitlines())
    bare = re.findall(r"\b(?!shape\b)\w+\[(?:[\w.]+,\s*)?\d+\]", code)
    sliced = re.findall(r"\[[A-Z]\w*\.\w+\s*:|:\s*[A-Z]\w*\.\w+\s*\]", code)
    assert not bare and not sliced, (bare, sliced)


def test_the_sample_rows_order_is_pinned():
    """The one order that carries meaning: the files' column order (readers go by the names
    stored with the data, but a file written today must read the same tomorrow)."""
    from exotrial.channels import CHANNELS, Ch

    assert [c.name for c in Ch] == [
        "t", "theta", "omega", "acc", "tau_s", "tau_cmd", "tau_ic", "I_c", "Omega_h", "x_ref",
        "x_h", "e_x", "theta_ref", "safety", "period", "tau_drive",
        "tau_mus", "a_flex", "a_ext"]
    assert [n for n, _ in CHANNELS] == [c.name for c in Ch]


def test_the_real_tick_imports_no_simulation():
    """pyproject.toml's contract, and the kernel's own imports: only control, taskmath,
    jit, trips and channels of the package."""
    text = (ROOT / "pyproject.toml").read_text("utf-8")
    assert 'source_modules = ["exotrial.kernel"]' in text
    allowed = {"control", "taskmath", "jit", "trips", "channels"}
    for path in (PKG / "kernel").glob("*.py"):
        for node in ast.walk(ast.parse(path.read_text("utf-8"))):
            if isinstance(node, ast.ImportFrom) and node.level == 2 and node.module:
                assert node.module.split(".")[0] in allowed, (path.name, node.module)


def test_the_gui_reads_only_the_runners_public_state():
    """A view over the runner (docs/architecture.md): no private member of it, no action
    called by name."""
    for path in (PKG / "gui").glob("*.py"):
        text = path.read_text("utf-8")
        assert not re.findall(r"\b(?:runner|r)\._[a-z]\w*", text), path.name
        assert not re.findall(r"getattr\(\s*self\.runner", text), path.name
