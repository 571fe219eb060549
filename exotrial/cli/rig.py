"""`exotrial-rig`: commission a rig before the first subject (nobody on the rig, arm free).

  exotrial-rig check --rig R [--out DIR]
  exotrial-rig identify --rig R --out NEW_RIG.yaml [--data DIR]
"""

from __future__ import annotations

import argparse
import datetime as _dt
import json
import sys
import time
from pathlib import Path

import numpy as np

from ..protocol.errors import ProtocolError
from ..provenance import add_version
from ..trips import Outcome
from ._common import EXIT_INVALID, EXIT_OK

EXIT_FAILED = 1  # a check row failed, or the rig could not be brought up


def _parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog="exotrial-rig", description="Commission a rig with nobody "
                                 "on it and the arm free: check its sensors, identify its arm.")
    add_version(ap)
    sub = ap.add_subparsers(dest="cmd", required=True)
    c = sub.add_parser("check", help="sensors present, fresh, at rest, right sign and scale")
    c.add_argument("--rig", required=True, help="rig file (path or bundled name)")
    c.add_argument("--out", default="data", help="folder for commissioning-<date-time>.json "
                   "and the run's HDF5 (default data/)")
    c.add_argument("--pulse", type=float, default=1.5, help="pulse torque, N m (at most 2)")
    c.add_argument("--host-probe-s", type=float, default=10.0, help="seconds of the host's "
                   "1 kHz timing probe (default 10; 0 leaves it out)")
    i = sub.add_parser("identify", help="fit I_arm, b_arm, k_arm, friction; write a rig file")
    i.add_argument("--rig", required=True, help="rig file (path or bundled name)")
    i.add_argument("--out", required=True, help="the new rig file to write (NEW_RIG.yaml)")
    i.add_argument("--data", default="data", help="folder for the run's HDF5, the report "
                   "and the frequency-response plot (default data/)")
    i.add_argument("--torque-cap", type=float, default=2.0, help="peak torque, N m (<= 5)")
    i.add_argument("--periods", type=int, default=4, help="multisine periods of 10 s fitted "
                   "(one more settles first)")
    r = sub.add_parser("safety-report", help="the hazard register, this build's tests, the "
                       "commissioning record and reaction times measured now, as HTML and JSON")
    r.add_argument("--rig", required=True, help="rig file (path or bundled name)")
    r.add_argument("--out", required=True, help="folder for safety-report.html and .json")
    r.add_argument("--record", help="the commissioning record (exotrial-rig check's JSON; "
                   "default: the rig file's can.commissioned)")
    r.add_argument("--test-results", help="this build's test results (default: the record "
                   ".ci/run kept for its commit)")
    r.add_argument("--repeats", type=int, default=5, help="measurements of each reaction "
                   "(default 5)")
    for p in (c, i):
        p.add_argument("--realtime", action="store_true", help="the 1 kHz wall clock (always "
                       "for backend can; sim and can_sim default to simulated time)")
        p.add_argument("--seed", type=int, default=1, help="simulated rigs: the noise seed")
    return ap


def _saturating(rig) -> list[str]:
    """The rig file's sensors whose range is smaller than normal use needs (rig-file check)."""
    from ..bus.sensors.plan import needs_of, saturation
    from ..device.limits import SafetyLimits
    from ..device.rigfile import sensor_plan

    plan = sensor_plan(rig)
    needs = needs_of(rig.drive.torque_limit, SafetyLimits().velocity_limit, rig.drive.I_arm,
                     rig.imu.radius_m)
    return saturation(plan, needs) if plan is not None else []


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    args = _parser().parse_args(argv)
    from ..device.unreachable import RigUnreachable

    try:
        if args.cmd == "check":
            return check(args)
        if args.cmd == "safety-report":
            return safety_report(args)
        return identify(args)
    except ProtocolError as e:  # the rig file, every problem located
        print(str(e), file=sys.stderr)
        return EXIT_INVALID
    except (RigUnreachable, ValueError, OSError) as e:
        print(f"exotrial-rig: {e}", file=sys.stderr)
        return EXIT_FAILED


def _session(args, cap: float, inject: dict | None = None):
    from ..commissioning.rig_session import RigSession

    clock = "realtime" if args.realtime else None
    data_dir = args.out if args.cmd == "check" else args.data
    return RigSession(args.rig, data_dir, cap, clock, args.seed, inject)


def check(args, inject: dict | None = None) -> int:
    from ..commissioning import check as ck
    from ..device import drive_watchdog
    from ..device.rigfile import rig_digest

    rs = _session(args, args.pulse, inject)
    torque, t_pulses = ck.signal_for_check(rs.ctl.dt, args.pulse)
    print(f"exotrial-rig check: rig {rs.rig.name} ({rs.rig.backend}, {rs.clock} clock); nobody "
          f"on the rig, the arm free; {len(torque) * rs.ctl.dt:.0f} s, pulses of "
          f"± {args.pulse} N m")
    with rs:
        idle_before = dict(rs.device.idle_status)
        data, info, path = rs.run(torque, "CHECK")
        time.sleep(0.3)  # a few idle cycles: the drive's state after the run
        idle_after = dict(rs.device.idle_status) or idle_before
        ready = dict(rs.ready_info)  # the rig as it came up (gone with the worker)
        rows = ck.bus_rows(rs.rig.backend, ready, idle_after)
        rows.append(ck.state_row(info, idle_after))
        watchdog = ready.get("watchdog") or {}
        host_loss = rs.device.host_loss()
        rows.append(ck.host_loss_row(host_loss, watchdog))
        probe = rs.device.host_probe(args.host_probe_s) if args.host_probe_s > 0 else {}
        if probe:
            rows += ck.host_rows(probe)
    dt = rs.ctl.dt
    if not info.done:
        rows.append(ck.Row("run", "pulse run", f"stopped at {len(data) * dt:.2f} s",
                           str(Outcome.COMPLETE), False, info.fault or info.stop_reason))
    rest_vals: dict = {}
    if len(data) > round(ck.REST_S / dt):
        rows += ck.sensor_rows(info.fresh, len(data), dt, rs.rig.drive.imu_rate_hz)
        if info.sensors:
            rows += ck.source_rows(info.sensors, data, dt, rs.rig.drive.imu_rate_hz,
                                   _saturating(rs.rig))
        rest, rest_vals = ck.rest_rows(data, dt)
        rows += rest
    if info.done:
        d = rs.rig.drive
        rows += ck.sign_rows(data, dt, d.J_m + d.J_p, d.b_m, d.I_arm, t_pulses)
    print(ck.format_table(rows))
    ok = all(r.ok for r in rows)
    report = {"rig_file": str(rs.rig_path), "rig": rs.rig.name, "backend": rs.rig.backend,
              "clock": rs.clock, "date": _dt.datetime.now().astimezone().isoformat(),
              "passed": ok, "rows": [r.as_dict() for r in rows], "rest": rest_vals,
              "drive_identity": ready.get("drive_identity"), "data_file": str(path),
              # the commissioning record a drive without 0x6007 needs (can.commissioned)
              "eds": (ready.get("eds") or {}).get("eds"),
              "eds_sha256": (ready.get("eds") or {}).get("eds_sha256"),
              "watchdog": watchdog, "host_loss": host_loss, "host": probe,
              # what the rig file set when commissioned (the safety report compares it)
              "rig_digest": rig_digest(rs.rig)}
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    dest = out / f"commissioning-{_dt.datetime.now().strftime('%Y%m%d-%H%M%S')}.json"
    n = 1
    while dest.exists():  # never overwrite a report
        n += 1
        dest = dest.with_name(f"{dest.stem.split('~')[0]}~{n}.json")
    dest.write_text(json.dumps(report, indent=2, default=str))
    failed = [r.name for r in rows if not r.ok]
    print(f"{'all checks passed' if ok else 'FAILED: ' + ', '.join(failed)} -> {dest}")
    if watchdog.get("needs_commissioning") and host_loss.get("ok"):
        why = ("it notices a lost host by life guarding" if watchdog.get("detection")
               == drive_watchdog.LIFE_GUARDING else "this drive has no 0x6007")
        print(f"{why}: sessions on it need this record; set "
              f"`can: commissioned: {dest.resolve()}` in the rig file")
    return EXIT_OK if ok else EXIT_FAILED


def safety_report(args) -> int:
    """The safety report of the rig and this build; exit 0 verified, 1 not (one line why)."""
    from ..device.rigfile import load_rig
    from ..protocol.bundled import resolve
    from ..safety.report import build_report, write

    if args.repeats < 1:
        print("exotrial-rig: --repeats must be at least 1", file=sys.stderr)
        return EXIT_INVALID
    rig_file = str(resolve("rigs", args.rig))
    load_rig(rig_file)  # a bad rig file: its located problems, before anything runs
    print(f"exotrial-rig safety-report: measuring the reaction times on {rig_file} "
          f"({args.repeats} of each, real time)")
    report = build_report(rig_file, args.record, args.test_results, args.repeats)
    json_path, html_path = write(report, Path(args.out))
    for x in report["reactions"]:
        if "median_ms" in x:
            print(f"  {x['name']:<42} median {x['median_ms']:6.1f} ms  p99 "
                  f"{x['p99_ms']:6.1f} ms  max {x['max_ms']:6.1f} ms  ({x['clock']} clock)")
    print(f"report: {html_path} and {json_path.name}")
    if report["verified"]:
        print(f"VERIFIED: rig {report['rig']['name']} on commit "
              f"{report['build']['commit'][:12]}")
        return EXIT_OK
    print(f"exotrial-rig: NOT VERIFIED: {'; '.join(report['refusals'])}", file=sys.stderr)
    return EXIT_FAILED


def identify(args, inject: dict | None = None) -> int:
    from ..commissioning import identify as idf
    from ..commissioning.excitation import PERIOD_S
    from ..commissioning.fit import UNITS, fit_arm, plot_frf
    from ..device.rigfile import load_rig
    from ..device.trial import CH

    if not 0 < args.torque_cap <= 5.0:
        raise ValueError(f"--torque-cap {args.torque_cap}: it must be in (0, 5] N m")
    out = Path(args.out)
    if out.exists():
        raise ValueError(f"{out}: already exists; exotrial-rig never overwrites a rig file")
    rs = _session(args, args.torque_cap, inject)
    dt = rs.ctl.dt
    torque, freqs, peak = idf.excitation(rs.rig, dt, args.torque_cap, args.periods,
                                         rs.limits.angle_min, rs.limits.angle_max)
    print(f"exotrial-rig identify: rig {rs.rig.name} ({rs.rig.backend}, {rs.clock} clock); "
          f"nobody on the rig, the arm free; multisine {freqs[0]:.1f}-{freqs[-1]:.0f} Hz, "
          f"{len(freqs)} lines, peak {np.max(np.abs(torque)):.2f} N m, predicted swing "
          f"± {peak:.2f} rad, {len(torque) * dt:.0f} s")
    with rs:
        data, info, path = rs.run(torque, "IDENTIFY")
    if not info.done:
        raise ValueError(f"the excitation run stopped at {len(data) * dt:.1f} s: "
                         f"{info.fault or info.stop_reason}; nothing was fitted")
    t0 = time.perf_counter()
    win = idf.fit_window(args.periods, dt)
    fit = fit_arm(data[win, CH["theta"]], data[win, CH["tau_s"]], dt, freqs, PERIOD_S)
    fit_s = time.perf_counter() - t0
    before = rs.rig.drive
    for k in ("I_arm", "b_arm", "k_arm", "coulomb", "tau_offset"):
        was = f"   (rig file: {getattr(before, k):.4g})" if hasattr(before, k) else ""
        print(f"  {k:<10} {fit.values[k]:>9.5g} ± {fit.ci95[k]:.2g} {UNITS[k]}{was}")
    print(f"  VAF {fit.vaf_percent:.2f} %, residual {fit.residual_rms:.3f} N m RMS, fit "
          f"{fit_s:.2f} s")
    text = idf.new_rig_text(rs.rig_path, out, fit, path, rs.rig.name)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(text)
    load_rig(out)  # the file written must load (ProtocolError otherwise)
    stem = Path(args.data) / f"identify-{_dt.datetime.now().strftime('%Y%m%d-%H%M%S')}"
    plot_frf(fit, stem.with_suffix(".png"), before.model_dump())
    stem.with_suffix(".json").write_text(json.dumps(
        {"rig_file": str(rs.rig_path), "new_rig_file": str(out), "data_file": str(path),
         "fit": fit.as_dict(), "fit_s": fit_s, "excitation_s": len(torque) * dt,
         "rig_before": before.model_dump()}, indent=2))
    print(f"-> {out} (the new rig file), {stem}.png (frequency response), {stem}.json")
    return EXIT_OK


if __name__ == "__main__":
    sys.exit(main())
