"""YAML -> pydantic model, with every problem located at file:line:column.

The YAML is composed into nodes (which keep their marks), turned into plain Python while
recording where each value stands, and validated; pydantic's error locations are mapped back to
those marks. Hostile or broken input (aliases, tabs, duplicate keys, non-UTF-8 bytes, huge files)
is refused before validation with a message that says what to change.
"""

from __future__ import annotations

import difflib
from collections.abc import Mapping
from pathlib import Path
from typing import Any, TypeVar

import yaml
from pydantic import BaseModel, ValidationError

from .bundled import bundled_names
from .errors import Problem, ProtocolError

MAX_FILE_BYTES = 1 << 20  # 1 MiB: a protocol is a few kilobytes; anything larger is a mistake
M = TypeVar("M", bound=BaseModel)

Marks = dict[tuple, tuple[int, int]]  # path -> (line, column), both 1-based


class _Located:
    """Plain data from YAML plus where each value (and each key) stands in the file."""

    def __init__(self, file: str):
        self.file = file
        self.values: Marks = {}
        self.keys: Marks = {}
        self.problems: list[Problem] = []

    def problem(self, mark: yaml.Mark | None, path: tuple, message: str, **kw: str) -> None:
        line, col = (mark.line + 1, mark.column + 1) if mark is not None else (None, None)
        self.problems.append(Problem(self.file, line, col, dotted(path), message, **kw))


def dotted(path: tuple) -> str:
    """('blocks', 3, 'catch', 0, 'trial') -> 'blocks[3].catch[0].trial'."""
    out = ""
    for part in path:
        out += f"[{part}]" if isinstance(part, int) else (f".{part}" if out else str(part))
    return out


def read_text(path: Path, what: str = "file") -> str:
    """Read a small UTF-8 text file or raise ProtocolError saying exactly what is wrong."""
    name = str(path)
    try:
        size = path.stat().st_size
    except OSError as e:
        msg = f"cannot open {what}: {e.strerror}"
        kind = {"protocol file": "protocols", "rig file": "rigs"}.get(what)
        hint = (f"give a path, or the name of a bundled {what}: "
                f"{', '.join(bundled_names(kind))}" if kind else "")
        raise ProtocolError([Problem(name, None, None, "", msg, hint=hint)]) from e
    if size > MAX_FILE_BYTES:
        raise ProtocolError(
            [
                Problem(
                    name, None, None, "", f"{what} is too large", f"<= {MAX_FILE_BYTES} bytes",
                    str(size), "a protocol or rig file is a few kilobytes; is this the right file?",
                )
            ]
        )
    raw = path.read_bytes()
    try:
        return raw.decode("utf-8")
    except UnicodeDecodeError as e:
        line = raw.count(b"\n", 0, e.start) + 1
        col = e.start - (raw.rfind(b"\n", 0, e.start) + 1) + 1
        raise ProtocolError(
            [
                Problem(
                    name, line, col, "", "not UTF-8 text", "UTF-8", f"byte 0x{raw[e.start]:02x}",
                    "save the file as UTF-8 (no Word documents or Latin-1 editors)",
                )
            ]
        ) from e


def parse_yaml(text: str, file: str) -> tuple[Any, _Located]:
    """Parse YAML text to plain data with marks; raise ProtocolError on any YAML-level problem."""
    loc = _Located(file)
    for lineno, line in enumerate(text.splitlines(), 1):
        col = line.find("\t")
        if col >= 0:
            loc.problems.append(
                Problem(file, lineno, col + 1, "", "tab character", "spaces", "tab",
                        "YAML indentation must use spaces; replace tabs with spaces")
            )
    if loc.problems:
        raise ProtocolError(loc.problems)
    if not text.strip() or all(ln.lstrip().startswith("#") or not ln.strip()
                               for ln in text.splitlines()):
        raise ProtocolError([Problem(file, 1, 1, "", "the file is empty",
                                     hint="start from protocols/demo.yaml")])
    try:
        _refuse_aliases(text, loc)
        loader = yaml.SafeLoader(text)
        try:
            node = loader.get_single_node()
        finally:
            loader.dispose()
    except yaml.MarkedYAMLError as e:
        mark = e.problem_mark or e.context_mark
        loc.problem(mark, (), f"YAML syntax: {e.problem or e.context}")
        raise ProtocolError(loc.problems) from e
    if loc.problems:
        raise ProtocolError(loc.problems)
    data = _to_python(node, (), loc, yaml.SafeLoader(""))
    return data, loc  # duplicate keys are in loc.problems: reported with the rest


def _refuse_aliases(text: str, loc: _Located) -> None:
    # Anchors and aliases can expand a small file into gigabytes ("billion laughs"), and no
    # protocol needs them: refuse them outright.
    for event in yaml.parse(text, Loader=yaml.SafeLoader):
        if isinstance(event, yaml.AliasEvent) or getattr(event, "anchor", None):
            loc.problem(event.start_mark, (), "YAML anchors and aliases are not allowed",
                        hint="write the values out in full")
            return


def _to_python(node: yaml.Node, path: tuple, loc: _Located, ctor: yaml.SafeLoader) -> Any:
    loc.values[path] = (node.start_mark.line + 1, node.start_mark.column + 1)
    if isinstance(node, yaml.MappingNode):
        out: dict[Any, Any] = {}
        for key_node, value_node in node.value:
            key = ctor.construct_object(key_node)
            if not isinstance(key, str | int | float | bool):
                loc.problem(key_node.start_mark, path, "keys must be plain words")
                continue
            if key in out:
                first = loc.keys[path + (key,)]
                loc.problem(key_node.start_mark, path + (key,), f"duplicate key `{key}`",
                            hint=f"it is already set at line {first[0]}; keep one")
                continue
            loc.keys[path + (key,)] = (key_node.start_mark.line + 1, key_node.start_mark.column + 1)
            out[key] = _to_python(value_node, path + (key,), loc, ctor)
        return out
    if isinstance(node, yaml.SequenceNode):
        return [_to_python(n, path + (i,), loc, ctor) for i, n in enumerate(node.value)]
    return ctor.construct_object(node)


def load_model(path: str | Path, model: type[M], vocabulary: set[str], what: str) -> M:
    """Load a YAML file into ``model``; raise ProtocolError listing every problem, located."""
    path = Path(path)
    text = read_text(path, what)
    return validate_text(text, str(path), model, vocabulary)


def validate_text(text: str, file: str, model: type[M], vocabulary: set[str],
                  semantic=None) -> M:
    """Validate YAML text; ``semantic(obj)`` lists cross-field problems (loc, msg, exp, found)."""
    data, loc = parse_yaml(text, file)
    if not isinstance(data, dict):
        raise ProtocolError([Problem(file, 1, 1, "", "the file must be a mapping of keys",
                                     "key: value lines", type(data).__name__)])
    try:
        obj = model.model_validate(data, context={"defer_semantics": True})
    except ValidationError as e:
        found = [_problem(err, data, loc, vocabulary) for err in e.errors()]
        raise ProtocolError(_in_file_order(loc.problems + found)) from e
    if loc.problems:
        raise ProtocolError(loc.problems)
    if semantic is not None:
        found = semantic(obj)
        if found:
            raise ProtocolError([_semantic_problem(p, data, loc) for p in found])
    return obj


def _in_file_order(problems: list[Problem]) -> list[Problem]:
    return sorted(problems, key=lambda p: (p.line or 0, p.column or 0))


def _resolve(loc_tuple: tuple, data: Any) -> tuple[tuple, bool]:
    """Map a pydantic loc to a data path, dropping discriminator tags; say if it exists."""
    path: tuple = ()
    cur = data
    for part in loc_tuple:
        in_dict = isinstance(cur, dict) and part in cur
        in_list = isinstance(cur, list) and isinstance(part, int) and 0 <= part < len(cur)
        if in_dict or in_list:
            path, cur = path + (part,), cur[part]
        elif isinstance(cur, dict) and part in cur.values():
            continue  # a union tag, e.g. 'assist' in ('blocks', 3, 'assist', 'trials')
        else:
            return path + (part,), False
    return path, True


def _where(loc: _Located, path: tuple, exists: bool, key: bool = False) -> tuple[int, int] | None:
    if exists:
        marks = loc.keys if key and path in loc.keys else loc.values
        return marks.get(path) or loc.values.get(path)
    parent = path[:-1]
    while parent not in loc.values and parent:
        parent = parent[:-1]
    return loc.values.get(parent)


def _problem(err: Mapping[str, Any], data: Any, loc: _Located, vocabulary: set[str]
             ) -> Problem:
    path, exists = _resolve(tuple(err["loc"]), data)
    kind = err["type"]
    found = "" if kind == "missing" else _short(err.get("input"))
    hint, expected = "", ""
    if kind == "extra_forbidden":
        name = str(path[-1])
        close = difflib.get_close_matches(name, sorted(vocabulary), n=1, cutoff=0.6)
        hint = f"did you mean `{close[0]}`?" if close else "remove it or check the spelling"
        message, found = f"unknown key `{name}`", ""
        mark = _where(loc, path, exists, key=True)
    elif kind == "missing":
        message = f"missing field `{path[-1]}`"
        hint = "add it (see docs/protocols.md)"
        mark = _where(loc, path, False)
    elif kind == "union_tag_invalid":
        ctx = err.get("ctx", {})
        tag, expected = str(ctx.get("tag", "")), str(ctx.get("expected_tags", ""))
        tags = [t.strip(" '") for t in expected.split(",")]
        close = difflib.get_close_matches(tag, tags, n=1)
        hint = f"did you mean `{close[0]}`?" if close else ""
        message = f"unknown {ctx.get('discriminator', 'kind').strip(chr(39))} `{tag}`"
        path = path + (ctx.get("discriminator", "'kind'").strip("'"),)
        mark, found = _where(loc, path, path in loc.values), tag
    else:
        message = err["msg"]
        expected = _expected(err)
        mark = _where(loc, path, exists)
    line, col = mark if mark else (None, None)
    return Problem(loc.file, line, col, dotted(path), message, expected, found, hint)


def _semantic_problem(p: tuple, data: Any, loc: _Located) -> Problem:
    loc_tuple, message, expected, found = p
    path, exists = _resolve(loc_tuple, data)
    mark = _where(loc, path, exists)
    if not exists:
        message += " (the default value)"
    line, col = mark if mark else (None, None)
    return Problem(loc.file, line, col, dotted(path), message, expected, found)


def _expected(err: Mapping[str, Any]) -> str:
    ctx = err.get("ctx") or {}
    for key, sym in (("gt", ">"), ("ge", ">="), ("lt", "<"), ("le", "<=")):
        if key in ctx:
            return f"{sym} {ctx[key]}"
    t = err["type"]
    if t.endswith("_type") or t.endswith("_parsing"):
        return t.split("_")[0]
    if t == "literal_error":
        return str(ctx.get("expected", ""))
    return ""


def _short(value: Any) -> str:
    text = repr(value)
    return text if len(text) <= 60 else text[:57] + "..."


def model_vocabulary(*models: type[BaseModel]) -> set[str]:
    """Every field name of the given models and the models nested in them (for 'did you mean')."""
    names: set[str] = set()
    todo = list(models)
    seen: set[type] = set()
    while todo:
        m = todo.pop()
        if m in seen:
            continue
        seen.add(m)
        for name, field in m.model_fields.items():
            names.add(name)
            todo += _nested_models(field.annotation)
    return names


def _nested_models(annotation: Any) -> list[type[BaseModel]]:
    import typing

    out = []
    if isinstance(annotation, type) and issubclass(annotation, BaseModel):
        return [annotation]
    for arg in typing.get_args(annotation):
        out += _nested_models(arg)
    return out
