"""`exotrial-design`: power and sample size for a follow-up study, from simulated studies of
the population calibrated against the paper, run on a Dask cluster (see docs/simulation.md,
"Planning a study")."""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

from ..provenance import add_version
from ._common import EXIT_INVALID, EXIT_OK, EXIT_UNFINISHED, EXIT_USAGE
from ._progress import Progress

EXIT_INTERRUPTED = 130


def build_parser() -> argparse.ArgumentParser:
    from ..design.effects import DEFAULT
    from ..design.plan import FIRST_SEED

    ap = argparse.ArgumentParser(
        prog="exotrial-design", description="Simulate many studies of the protocol with the "
        "simulated population and report, per effect and subject count, the power to detect "
        "it (share of studies with p < alpha), on a local Dask cluster or an existing one.")
    add_version(ap)
    ap.add_argument("--protocol", default="sprint-inertia-compensation",
                    help="protocol file or bundled name (default: the paper's)")
    ap.add_argument("--rig", default="sim", help="a simulated rig file (backend: sim)")
    ap.add_argument("--subjects", default="4,6,8,12,16",
                    help="subject counts per study, comma-separated (default 4,6,8,12,16)")
    ap.add_argument("--studies", type=int, default=200,
                    help="simulated studies per subject count (default 200)")
    ap.add_argument("--effects", default=DEFAULT,
                    help=f"MEASURE:TEST items, TEST a pair U,B / U,A / B,A (eq. (12)'s R "
                    f"against 0, t-test) or 'condition' (the ANOVA); default {DEFAULT!r}")
    ap.add_argument("--alpha", type=float, default=0.05, help="significance level")
    ap.add_argument("--seed", type=int, default=FIRST_SEED,
                    help=f"first subject seed of the design (default {FIRST_SEED})")
    ap.add_argument("--spread-scale", type=float, default=1.0, metavar="K",
                    help="widen the population's personal factors K times (default 1: as "
                    "calibrated against the paper)")
    ap.add_argument("--no-paper-interval", dest="paper_interval", action="store_false",
                    help="simulate the calibrated population only (default: also the two "
                    "spreads that bound the 90 %% interval of the paper's between-subject "
                    "s.d., so the recommended n comes with its range; 3x the sessions)")
    ap.add_argument("--out", required=True, help="output folder; an interrupted design "
                    "resumes from the studies kept there")
    ap.add_argument("--workers", type=int, default=0,
                    help="local cluster: worker processes (default: one per core)")
    ap.add_argument("--scheduler", metavar="ADDRESS", help="run on an existing Dask "
                    "scheduler (tcp://host:8786 on a trusted network only; tls://... with "
                    "--tls-*)")
    ap.add_argument("--tls-ca-file", help="tls://: the CA certificate of the cluster")
    ap.add_argument("--tls-cert", help="tls://: this client's certificate")
    ap.add_argument("--tls-key", help="tls://: this client's private key")
    return ap


def make_plan(args):
    from ..design.effects import parse
    from ..design.plan import DesignPlan
    from ..device.rigfile import load_rig
    from ..protocol import load_protocol, resolve
    from ..provenance import software

    try:
        counts = tuple(int(x) for x in args.subjects.split(","))
    except ValueError:
        raise ValueError(f"--subjects {args.subjects!r}: give counts like 4,6,8") from None
    if any(n < 2 for n in counts) or len(set(counts)) != len(counts):
        raise ValueError(f"--subjects {args.subjects!r}: distinct counts of 2 or more")
    if args.studies < 1:
        raise ValueError("--studies: at least 1")
    if not 0 < args.alpha < 1:
        raise ValueError("--alpha: between 0 and 1")
    if args.spread_scale < 0:
        raise ValueError("--spread-scale: 0 or more")
    proto, rig = resolve("protocols", args.protocol), resolve("rigs", args.rig)
    load_protocol(proto)  # ProtocolError: file:line:col, before any cluster starts
    r = load_rig(rig)
    if r.backend != "sim":
        raise ValueError(f"--rig {args.rig}: backend {r.backend!r}; a design simulates its "
                         "sessions on a simulated rig (backend: sim)")
    sw = software()
    return DesignPlan(proto.stem, proto.read_text(encoding="utf-8"), rig.stem,
                      rig.read_text(encoding="utf-8"), counts, args.studies,
                      parse(args.effects), args.alpha, args.seed, args.spread_scale,
                      {"commit": sw["commit"], "version": sw["version"],
                       "dirty": sw.get("dirty")})


class SessionProgress:
    """Every session, with rate and ETA: a tqdm bar in a terminal, else a line every 5 %."""

    def __init__(self, total: int):
        self.total, self.done, self.fresh = total, 0, 0
        self.t0 = time.perf_counter()
        self.bar = Progress(total, "session", "sessions", sys.stderr)
        self.every = max(1, total // 20)

    def __call__(self, info: dict) -> None:
        self.done += 1
        self.fresh += not info.get("resumed")
        if self.bar.bar is not None:
            self.bar.step()
        elif self.done % self.every == 0 or self.done == self.total:
            rate = self.fresh / max(time.perf_counter() - self.t0, 1e-9)
            pace = (f"{rate:.2f}/s, ETA {(self.total - self.done) / rate:.0f} s" if rate > 0
                    else "kept from an earlier run")
            print(f"exotrial-design: {self.done}/{self.total} sessions, {pace}",
                  file=sys.stderr, flush=True)

    def close(self) -> None:
        self.bar.close()


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    from ..protocol import ProtocolError

    try:
        plan = make_plan(args)
    except (ValueError, ProtocolError) as e:
        print(f"exotrial-design: {e}", file=sys.stderr)
        return EXIT_USAGE if not isinstance(e, ProtocolError) else EXIT_INVALID
    import pandas as pd

    from ..design import engine, power, report

    try:
        sec = (engine.security(args.tls_ca_file, args.tls_cert, args.tls_key)
               if args.scheduler and args.scheduler.startswith("tls://") else None)
    except engine.DesignError as e:
        print(f"exotrial-design: {e}", file=sys.stderr)
        return EXIT_USAGE
    if args.scheduler and args.scheduler.startswith("tcp://") and not _loopback(args.scheduler):
        print("exotrial-design: note: a plain tcp:// scheduler runs whatever its clients "
              "send and sends results unencrypted: use it on a trusted network only "
              "(tls:// otherwise)", file=sys.stderr)
    out = Path(args.out)
    workers = args.workers or os.cpu_count() or 1
    populations = _populations(plan, out, args.paper_interval)
    total = sum(p.sessions for p, _ in populations)
    bar = SessionProgress(total)
    t0 = time.perf_counter()
    try:
        with engine.cluster(args.scheduler, workers, sec) as client:
            info = engine.check_workers(client, plan.software["commit"])
            where = args.scheduler or f"a local cluster of {len(info)} worker processes"
            spreads = ", ".join(f"{p.spread:g}" for p, _ in populations)
            print(f"exotrial-design: {total} sessions ({plan.studies} studies x "
                  f"{'+'.join(map(str, plan.subjects))} subjects, spread scale {spreads}) "
                  f"on {where}", file=sys.stderr)
            tables = [power.power_table(p, engine.run(p, folder, client, bar))
                      for p, folder in populations]
    except KeyboardInterrupt:
        bar.close()
        kept = [str(d) for _, folder in populations for d in (folder / "studies",
                                                              folder / "sessions")
                if d.is_dir() and any(d.iterdir())]
        print("exotrial-design: interrupted: " + (
            f"what finished is kept under {' and '.join(kept)}; run the same command again "
            "to go on" if kept else "no session had finished, nothing was kept"),
              file=sys.stderr)
        return EXIT_INTERRUPTED
    except engine.DesignError as e:
        bar.close()
        print(f"exotrial-design: {e}", file=sys.stderr)
        return EXIT_UNFINISHED
    bar.close()
    wall = time.perf_counter() - t0
    table = pd.concat(tables, ignore_index=True)
    doc = report.write(plan, table, out, {"wall_s": wall, "workers": len(info),
                                          "fresh_sessions": bar.fresh})
    print(summary(table, doc))
    print(f"-> {out}/design.csv, design.json, design.html, power_curve.png "
          f"({bar.fresh} sessions simulated in {wall:.0f} s)")
    return EXIT_OK


def _populations(plan, out: Path, paper_interval: bool) -> list:
    """The plan at its own spread (its results in ``out``) and, asked for and at the
    calibrated spread, at the two spreads bounding the paper's interval (``out/spread-K``)."""
    from dataclasses import replace

    from ..design.interval import spread_bounds

    if not paper_interval or plan.spread != 1.0:
        return [(plan, out)]
    return [(plan, out)] + [(replace(plan, spread=k), out / f"spread-{k:g}")
                            for k in spread_bounds()]


def summary(table, doc: dict) -> str:
    lines = [f"caveat: {doc['caveat']}", f"{'effect':<24} {'spread':>6} {'subjects':>8} "
             f"{'studies':>7} {'power':>6} {'95 % interval':>14} {'mean':>7} {'sd':>6}"]
    for r in table.itertuples(index=False):
        ci = f"[{r.power_ci_low:.2f}, {r.power_ci_high:.2f}]"
        lines.append(f"{r.effect:<24} {r.spread:>6g} {r.subjects:>8} {r.studies:>7} "
                     f"{r.power:>6.2f} {ci:>14} {r.effect_mean:>7.1f} {r.effect_sd:>6.1f}")
    lines += doc["recommendations"] + doc["warnings"]
    return "\n".join(lines)


def _loopback(address: str) -> bool:
    host = address.split("://", 1)[-1].rsplit(":", 1)[0].strip("[]")
    return host in ("127.0.0.1", "localhost", "::1")


if __name__ == "__main__":
    sys.exit(main())
