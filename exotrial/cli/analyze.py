"""`exotrial-analyze`: the paper's measures, statistics and figures from recorded sessions."""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

from ..provenance import add_version
from ..storage import StorageError
from ._common import EXIT_INVALID, EXIT_OK
from ._progress import Progress

EXIT_INTERRUPTED = 130  # Ctrl-C, as shells report it


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    ap = argparse.ArgumentParser(
        prog="exotrial-analyze", description="PATH... are session folders, subject folders or "
        "a study folder; 'impedance' draws Figure 4 from the controller model and reports the "
        "most negative I_c a passive leg stays stable with.")
    add_version(ap)
    ap.add_argument("paths", nargs="+", metavar="PATH")
    ap.add_argument("--out", default="analysis", help="output folder (default analysis/)")
    ap.add_argument("--jobs", type=int, default=0, help="sessions measured at once (default: "
                    "the number of cores); the result is the serial one")
    args = ap.parse_args(argv)
    out = Path(args.out)
    if args.paths == ["impedance"]:
        from ..analysis.figures import figure4
        from ..control.params import LegParams
        from ..control.stability import most_negative_stable_ic

        out.mkdir(parents=True, exist_ok=True)
        print("\n".join(str(out / f) for f in figure4(out)))
        leg = LegParams()
        print(f"passive leg (I_h {leg.I_h}, b_h {leg.b_h}, k {leg.k_h + leg.k_grav} N m/rad) "
              f"stable down to I_c = {most_negative_stable_ic(leg):.3f} kg m^2")
        return EXIT_OK
    from ..analysis import grading
    from ..analysis.figures import all_figures
    from ..analysis.report import write_report
    from ..analysis.study import analyse, write_tables

    t0 = time.perf_counter()

    bars: list[Progress] = []

    def progress(done: int, total: int, row: dict) -> None:
        if not bars:
            bars.append(Progress(total, "trial"))
        bars[0].step(f"{done}/{total} {row.get('subject', '')} {row.get('condition', '')} "
                     f"#{row.get('trial', '')}" if row else f"{done}/{total} (left out)")

    jobs = args.jobs or os.cpu_count() or 1
    try:
        study = analyse(args.paths, progress, jobs)
    except StorageError as e:
        print(f"exotrial-analyze: {e}", file=sys.stderr)
        return EXIT_INVALID
    except KeyboardInterrupt:
        print("exotrial-analyze: interrupted; nothing was written", file=sys.stderr)
        return EXIT_INTERRUPTED
    finally:
        for b in bars:
            b.close()
    for s in study.skipped:
        print(f"exotrial-analyze: left out {s['file']}: {s['problem']}", file=sys.stderr)
    if not len(study.trials):
        print("exotrial-analyze: no trial could be analysed", file=sys.stderr)
        return EXIT_INVALID
    summary = write_tables(study, out)
    figs = all_figures(study, summary, out)
    report = write_report(summary, figs, out)
    tc = summary["measures"]["t_c"]["percentage_variation"]
    print(f"{len(study.trials)} trials, {summary['n_subjects']} subjects in "
          f"{time.perf_counter() - t0:.1f} s -> {out}/trials.csv, summary.json, {report.name}")
    print("t_c variations: " + ", ".join(f"{k} {v['mean']:+.1f} ± {v['sem']:.1f} % (n = "
                                         f"{v.get('n', 0)}, p = {v.get('p', float('nan')):.2g})"
                                         for k, v in tc.items()))
    print(f"graded against the paper: {summary['grading']['score']} (report.html)")
    print(grading.table(summary["grading"]["rows"]))
    for lost in summary.get("left_out", []):
        print(f"  left out: {lost['text']}")
    return EXIT_OK


if __name__ == "__main__":
    sys.exit(main())
