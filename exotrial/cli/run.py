"""`exotrial-run`: headless sessions with the simulated subject, protocol checks, the schema."""

from __future__ import annotations

import argparse
import json
import logging
import os
import sys
import threading
import time
from concurrent.futures import ThreadPoolExecutor, wait
from pathlib import Path

from ..protocol import ProtocolError, expand, expected_duration_s, load_protocol, protocol_schema
from ..protocol.bundled import bundled_names, resolve
from ..provenance import add_version
from ..storage import StorageError
from ..storage.ids import InvalidId
from ._common import EXIT_INVALID, EXIT_OK, EXIT_UNFINISHED, EXIT_USAGE
from ._progress import Progress


def build_parser() -> argparse.ArgumentParser:
    ap = add_version(argparse.ArgumentParser(prog="exotrial-run", description=__doc__))
    ap.add_argument("--schema", nargs="?", const="protocol", choices=("protocol", "rig"),
                    help="print the JSON Schema of protocol files (default) or rig files")
    ap.add_argument("--check", nargs="+", metavar="FILE", help="validate protocol and rig "
                    "files (told apart by their content)")
    ap.add_argument("--protocol", help="protocol YAML to run, or a bundled protocol's name "
                    f"({', '.join(bundled_names('protocols'))})")
    ap.add_argument("--subject", default="sim01", help="subject id (default sim01)")
    ap.add_argument("--operator", default="", help="operator name")
    ap.add_argument("--rig", help="rig file, or a bundled rig's name (default: sim; on "
                    "--resume: the rig the session recorded; bundled: "
                    f"{', '.join(bundled_names('rigs'))})")
    ap.add_argument("--seed", type=int, default=1, help="simulated subject seed")
    ap.add_argument("--out", default="data", help="data folder (default data/)")
    ap.add_argument("--subjects", type=int, default=0,
                    help="run N simulated subjects (seeds seed..seed+N-1) into --out")
    ap.add_argument("--jobs", type=int, default=0, help="--subjects: sessions at once "
                    "(default: the number of cores); results are the serial run's")
    ap.add_argument("--resume", metavar="SESSION", help="continue an interrupted session")
    ap.add_argument("--realtime", action="store_true",
                    help="run the worker at wall-clock 1 kHz with countdown and rest "
                         "(default: simulated time, as fast as possible)")
    return ap


from ..device.limits import SafetyLimits  # noqa: E402 - light (a dataclass)
from ..session.events import RunnerEvent  # noqa: E402 - light (an enum)


def check(files: list[str]) -> int:
    """Validate protocol and rig files (a rig file is told by its content); print a summary
    of each valid one and every problem, located."""
    from ..device.rigfile import load_rig, looks_like_rig

    status = EXIT_OK
    for f in files:
        try:
            path = resolve("protocols", f)
            is_rig = path.is_file() and looks_like_rig(path.read_text(encoding="utf-8",
                                                                      errors="replace"))
            p = load_rig(f) if is_rig else load_protocol(f)
        except ProtocolError as e:
            status = EXIT_INVALID
            print(f"{f}: INVALID ({len(e.problems)} problem{'s' * (len(e.problems) != 1)})")
            for prob in e.problems:
                print(f"  {prob}")
            continue
        print(rig_summary(f, p) if is_rig else summary(f, p))
    return status


def rig_summary(f: str, r) -> str:
    """One valid rig file: its backend, drive model and, over CAN, its drive and watchdog."""
    d = r.drive
    lines = [f"{f}: OK — rig {r.name}, backend {r.backend}, I_arm {d.I_arm} kg m^2, torque "
             f"limit {d.torque_limit} N m, IMU {r.imu.mode}"]
    if r.can is not None:
        c = r.can
        eds = c.eds or ("the simulated drive's own" if r.backend == "can_sim" else
                        "none (the start-up cannot check the drive against its EDS)")
        lines.append(f"  CAN {c.interface}:{c.channel} at {c.bitrate} bit/s, drive node "
                     f"{c.node_id}, EDS {eds}")
        if c.commissioned:
            lines.append(f"  commissioning record {c.commissioned}")
    if r.backend != "sim":
        lines += sensor_lines(r)
    return "\n".join(lines)


def sensor_lines(r) -> list[str]:
    """Each sensor's source, and a warning for each that would saturate in normal use."""
    from ..bus.sensors.plan import needs_of, saturation
    from ..device.rigfile import sensor_plan

    plan = sensor_plan(r)
    lines = [f"  sensor {q}: {c.source}, {c.where}" for q, c in plan.channels.items()]
    needs = needs_of(r.drive.torque_limit, SafetyLimits().velocity_limit, r.drive.I_arm,
                     r.imu.radius_m)
    lines += [f"  WARNING: {w}" for w in saturation(plan, needs)]
    return lines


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


#: the session-log events the terminal shows (as the log words them), beside the bar
SHOWN = frozenset({"fault", "calibrated", "tared", "worker_silent", "warning"})


class _ToBar(logging.Handler):
    """The session log's records, the ones a person at the terminal needs, as bar notes."""

    def __init__(self, bar: Progress, label: str):
        super().__init__(logging.INFO)
        self.bar, self.label = bar, label

    def emit(self, record: logging.LogRecord) -> None:
        if getattr(record, "event", "") in SHOWN:
            self.bar.note(f"{self.label}  {record.getMessage()}")


def progress(runner, label: str = "", bar: Progress | None = None) -> Progress:
    """A progress bar in a terminal (one plain line per finished trial otherwise); a study
    passes its own bar, shared by its sessions. Faults and values set are the session log's
    records, shown by a handler on its logger."""
    total = len(runner.s.plans)
    bar = bar or Progress(total - runner.next_index, "trial", label)

    def on(what: str, info: dict) -> None:
        if what == RunnerEvent.TRIAL_ENDED:
            t_c = "-" if info["t_c"] is None else f"{info['t_c']:.2f} s"
            bar.step(f"{label}{info['done']:>3}/{total} {info['plan']:<16} t_c={t_c:<8} "
                     f"{info['outcome']}")

    runner.listeners.append(on)
    runner.log.logger.addHandler(_ToBar(bar, label))
    return bar


_said_first_run = threading.Event()


def _say_first_run() -> None:
    """Once: the first worker will compile its loop (a wait of ~20 s, said before it)."""
    from ..jit.cache import first_run_notice

    notice = first_run_notice()
    if notice and not _said_first_run.is_set():
        _said_first_run.set()
        print(f"exotrial-run: {notice}", file=sys.stderr)


def run_one(args, seed: int, subject: str, out: str, study: Study | None = None) -> int:
    from ..device.client import WorkerDied
    from ..jit.cache import progress_while
    from ..session.runner import ActionRefused
    from ..session.setup import bring_up, new_session, resume_session

    clock = "realtime" if args.realtime else "fast"
    if study is not None and study.cancelled:
        return EXIT_UNFINISHED  # the study was stopped before this subject began
    runner = (resume_session(args.resume, clock, args.rig) if args.resume
              else new_session(args.protocol, args.rig or "sim", subject, out, seed,
                               args.operator, clock))
    subject = runner.s.store.manifest.get("subject", subject)  # resumed: the session's own
    if study is not None:
        study.started(runner)
    for notice in runner.notices:
        print(f"exotrial-run: {notice}", file=sys.stderr)
    _say_first_run()
    with progress_while(lambda line: print(f"exotrial-run: {line}", file=sys.stderr)):
        bring_up(runner, new=not args.resume)  # a rig that never came up: RigUnreachable
    assert runner.device is not None  # bring_up started it
    if clock == "realtime":
        info = runner.device.ready_info
        print(f"exotrial-run: real-time loop: {info.get('policy')}, spinning the last "
              f"{info.get('spin_us', 0):.0f} µs of each period", file=sys.stderr)
    load = runner.device.ready_info.get("bus_load")
    if load:
        print(f"exotrial-run: CAN bus load {load['share']:.0%} ({load['frames_per_s']:.0f} "
              f"frames/s, {load['bits_per_s'] / 1000:.0f} kbit/s)", file=sys.stderr)
    bar = progress(runner, f"{subject} " if args.subjects else "",
                   study.bar if study is not None else None)
    own_bar = study is None
    t0 = time.perf_counter()
    try:
        runner.run_all()
    except (ActionRefused, WorkerDied, RuntimeError) as e:  # never a traceback to an operator
        if own_bar:
            bar.close()
        cancelled = study is not None and study.cancelled
        if (cancelled and not args.resume and not runner.s.store.manifest["trials"]
                and runner.s.store.discard()):  # Ctrl-C before this subject's first trial
            print(f"exotrial-run: {subject}: stopped before its first trial: nothing was "
                  "recorded, its folder is removed", file=sys.stderr)
        else:
            print(f"exotrial-run: {subject}: session stopped: {e}\n  the session is kept and "
                  f"resumable: exotrial-run --resume {runner.s.store.folder}", file=sys.stderr)
        return EXIT_UNFINISHED
    if own_bar:
        bar.close()
    wall = time.perf_counter() - t0
    size = sum(f.stat().st_size for f in runner.s.store.folder.iterdir())
    bar.note(f"{subject}: {len(runner.results)} trials in {wall:.1f} s wall, "
             f"{size / 2**20:.1f} MB -> {runner.s.store.folder}")
    return EXIT_OK


class Study:
    """Simulated subjects run ``jobs`` at a time (threads: each session's work is in its own
    worker process), one progress bar over every trial, and a clean stop on Ctrl-C: each
    running session aborts its trial and stops (every finished trial kept, resumable), no
    subject not yet begun is started, and no worker process is left behind."""

    def __init__(self, args, trials_per_subject: int):
        self.args = args
        self.seeds = [args.seed + i for i in range(args.subjects)]
        self.jobs = max(1, min(args.jobs or os.cpu_count() or 1, len(self.seeds)))
        self.bar = Progress(trials_per_subject * len(self.seeds), "trial", "study")
        self.runners: list = []
        self.cancelled = False
        self._lock = threading.Lock()

    def started(self, runner) -> None:
        with self._lock:
            self.runners.append(runner)
            if self.cancelled:
                runner.cancel("the study was interrupted (Ctrl-C)")

    def cancel(self) -> None:
        with self._lock:
            self.cancelled = True
            for r in self.runners:
                r.cancel("the study was interrupted (Ctrl-C)")

    def run(self) -> int:
        t0 = time.perf_counter()
        with ThreadPoolExecutor(self.jobs, thread_name_prefix="subject") as ex:
            futures = [ex.submit(run_one, self.args, seed, f"sim{seed:02d}", self.args.out, self)
                       for seed in self.seeds]
            try:
                while not all(f.done() for f in futures):
                    wait(futures, timeout=0.2)
            except KeyboardInterrupt:
                self.bar.note("exotrial-run: interrupted: stopping every session (finished "
                              "trials are kept)")
                self.cancel()
                wait(futures)
        self.bar.close()
        codes = [f.result() if (e := f.exception()) is None else _code(e) for f in futures]
        done = codes.count(EXIT_OK)
        print(f"study: {done} of {len(self.seeds)} subjects complete, {self.jobs} at a time, "
              f"in {time.perf_counter() - t0:.1f} s wall -> {self.args.out}")
        return max(codes)


def _code(e: BaseException) -> int:
    print(f"exotrial-run: {e}", file=sys.stderr)
    return EXIT_INVALID


def main(argv: list[str] | None = None) -> int:
    ap = build_parser()
    args = ap.parse_args(argv)
    if args.schema:
        from ..device.rigfile import rig_schema

        print(json.dumps(rig_schema() if args.schema == "rig" else protocol_schema(), indent=2))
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
    from ..device.start import start_early

    start_early()  # the workers' forkserver loads while this process imports the session
    from ..device.unreachable import RigUnreachable
    from ..session.setup import RigChanged  # imported here: --check and --schema stay light

    try:
        if args.subjects:
            plans = expand(load_protocol(resolve("protocols", args.protocol)))
            return Study(args, len(plans)).run()
        return run_one(args, args.seed, args.subject, args.out)
    except ProtocolError as e:
        print(f"exotrial-run: invalid input:\n{e}", file=sys.stderr)
        return EXIT_INVALID
    except (StorageError, InvalidId, RigChanged, RigUnreachable) as e:
        print(f"exotrial-run: {e}", file=sys.stderr)
        return EXIT_INVALID


if __name__ == "__main__":
    sys.exit(main())
