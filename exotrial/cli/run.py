"""`exotrial-run`: headless sessions, protocol checks and the protocol JSON Schema."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from ..protocol import ProtocolError, expand, expected_duration_s, load_protocol, protocol_schema
from ._common import EXIT_INVALID, EXIT_OK, EXIT_USAGE


def build_parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog="exotrial-run", description=__doc__)
    ap.add_argument("--schema", action="store_true", help="print the protocol JSON Schema")
    ap.add_argument("--check", nargs="+", metavar="FILE", help="validate protocol files")
    return ap


def check(files: list[str]) -> int:
    """Validate protocol files; print a summary of each valid one and every problem."""
    status = EXIT_OK
    for f in files:
        try:
            p = load_protocol(f)
        except ProtocolError as e:
            status = EXIT_INVALID
            print(f"{f}: INVALID ({len(e.problems)} problem{'s' * (len(e.problems) != 1)})")
            for prob in e.problems:
                print(f"  {prob}")
            continue
        print(summary(f, p))
    return status


def summary(f: str, p) -> str:
    plans = expand(p)
    lines = [f"{f}: OK — {p.name} v{p.version}, {len(plans)} trials, "
             f"about {expected_duration_s(p, plans) / 60:.1f} min"]
    blocks: dict[tuple[int, str], list] = {}
    for plan in plans:
        blocks.setdefault((plan.block, plan.condition.value), []).append(plan)
    for (_, cond), ps in blocks.items():
        catch = ", ".join(f"#{q.index} {q.catch.value}" for q in ps if q.catch)
        dropped = sum(q.dropped for q in ps)
        lines.append(f"  {cond:<12} {len(ps):>2} trials, {sum(q.duration_s for q in ps):6.1f} s"
                     + (f", {dropped} dropped" if dropped else "")
                     + (f", catch {catch}" if catch else ""))
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    ap = build_parser()
    args = ap.parse_args(argv)
    if args.schema:
        print(json.dumps(protocol_schema(), indent=2))
        return EXIT_OK
    if args.check:
        missing = [f for f in args.check if not Path(f).exists()]
        if missing:
            print(f"exotrial-run: no such file: {', '.join(missing)}", file=sys.stderr)
            return EXIT_USAGE
        return check(args.check)
    ap.print_usage(sys.stderr)
    print("exotrial-run: give --check FILE..., --schema, or a session to run", file=sys.stderr)
    return EXIT_USAGE


if __name__ == "__main__":
    sys.exit(main())
