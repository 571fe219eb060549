"""`exotrial-run`: headless sessions with the simulated subject, protocol checks, the schema."""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

from ..protocol import ProtocolError, expand, expected_duration_s, load_protocol, protocol_schema
from ..storage import StorageError
from ..storage.ids import InvalidId
from ._common import EXIT_INVALID, EXIT_OK, EXIT_UNFINISHED, EXIT_USAGE
from ._progress import Progress


def build_parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog="exotrial-run", description=__doc__)
    ap.add_argument("--schema", action="store_true", help="print the protocol JSON Schema")
    ap.add_argument("--check", nargs="+", metavar="FILE", help="validate protocol files")
    ap.add_argument("--protocol", help="protocol YAML to run, or a bundled protocol's name "
                    "(demo, sprint-inertia-compensation)")
    ap.add_argument("--subject", default="sim01", help="subject id (default sim01)")
    ap.add_argument("--operator", default="", help="operator name")
    ap.add_argument("--rig", help="rig file, or a bundled rig's name (default: sim; on "
                    "--resume: the rig the session recorded)")
    ap.add_argument("--seed", type=int, default=1, help="simulated subject seed")
    ap.add_argument("--out", default="data", help="data folder (default data/)")
    ap.add_argument("--subjects", type=int, default=0,
                    help="run N simulated subjects (seeds seed..seed+N-1) into --out")
    ap.add_argument("--resume", metavar="SESSION", help="continue an interrupted session")
    ap.add_argument("--realtime", action="store_true",
                    help="run the worker at wall-clock 1 kHz with countdown and rest "
                         "(default: simulated time, as fast as possible)")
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


def progress(runner, label: str = "") -> Progress:
    """A progress bar in a terminal (one plain line per finished trial otherwise)."""
    total = len(runner.s.plans)
    bar = Progress(total - runner.next_index, "trial", label)

    def on(what: str, info: dict) -> None:
        if what == "trial_ended":
            t_c = "-" if info["t_c"] is None else f"{info['t_c']:.2f} s"
            bar.step(f"{label}{info['done']:>3}/{total} {info['plan']:<16} t_c={t_c:<8} "
                     f"{info['outcome']}")
        elif what == "calibrated":
            bar.note(f"{label}  calibrated I_c = {info['I_c']:.3f} kg m^2 ({info['why']})")
        elif what == "fault":
            bar.note(f"{label}  FAULT: {info['reason']}")
        elif what == "tared":
            bar.note(f"{label}  sensor zero: torque {info['tau_offset']:+.3f} N m, IMU "
                     f"{info['imu_bias']:+.3f} rad/s^2")

    runner.listeners.append(on)
    return bar


def run_one(args, seed: int, subject: str, out: str) -> int:
    from ..device.client import WorkerDied
    from ..session.runner import ActionRefused
    from ..session.setup import bring_up, new_session, resume_session

    clock = "realtime" if args.realtime else "fast"
    runner = (resume_session(args.resume, clock, args.rig) if args.resume
              else new_session(args.protocol, args.rig or "sim", subject, out, seed,
                               args.operator, clock))
    for notice in runner.notices:
        print(f"exotrial-run: {notice}", file=sys.stderr)
    bring_up(runner, new=not args.resume)  # a rig that never came up: RigUnreachable
    load = runner.device.ready_info.get("bus_load")
    if load:
        print(f"exotrial-run: CAN bus load {load['share']:.0%} ({load['frames_per_s']:.0f} "
              f"frames/s, {load['bits_per_s'] / 1000:.0f} kbit/s)", file=sys.stderr)
    bar = progress(runner, f"{subject} " if args.subjects else "")
    t0 = time.perf_counter()
    try:
        runner.run_all()
    except (ActionRefused, WorkerDied, RuntimeError) as e:  # never a traceback to an operator
        bar.close()
        print(f"exotrial-run: session stopped: {e}\n  the session is kept and resumable: "
              f"exotrial-run --resume {runner.s.store.folder}", file=sys.stderr)
        return EXIT_UNFINISHED
    bar.close()
    wall = time.perf_counter() - t0
    size = sum(f.stat().st_size for f in runner.s.store.folder.iterdir())
    print(f"{subject}: {len(runner.results)} trials in {wall:.1f} s wall, "
          f"{size / 2**20:.1f} MB -> {runner.s.store.folder}")
    return EXIT_OK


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
    if not (args.protocol or args.resume):
        ap.print_usage(sys.stderr)
        print("exotrial-run: give --protocol P, --resume SESSION, --check FILE... or --schema",
              file=sys.stderr)
        return EXIT_USAGE
    from ..device.unreachable import RigUnreachable
    from ..session.setup import RigChanged  # imported here: --check and --schema stay light

    try:
        if args.subjects:
            codes = [run_one(args, args.seed + i, f"sim{args.seed + i:02d}", args.out)
                     for i in range(args.subjects)]
            return max(codes)
        return run_one(args, args.seed, args.subject, args.out)
    except ProtocolError as e:
        print(f"exotrial-run: invalid input:\n{e}", file=sys.stderr)
        return EXIT_INVALID
    except (StorageError, InvalidId, RigChanged, RigUnreachable) as e:
        print(f"exotrial-run: {e}", file=sys.stderr)
        return EXIT_INVALID


if __name__ == "__main__":
    sys.exit(main())
