"""`exotrial-export`: sessions or whole studies as NWB, MAT or CSV files, one per session."""

from __future__ import annotations

import argparse
import csv
import sys
import time
from pathlib import Path

from ..provenance import add_version
from ..storage import StorageError, find_sessions, read_session
from ._common import EXIT_INVALID, EXIT_OK, EXIT_USAGE
from ._progress import Progress

SUBJECT_FIELDS = ("subject_id", "age", "sex", "species", "description")


def read_subjects(path: Path) -> dict[str, dict[str, str]]:
    """The lab's subject table (CSV with a header: subject_id, age, sex, species,
    description; only subject_id is required): what NWB wants and exotrial does not record."""
    with open(path, newline="") as f:
        rows = list(csv.DictReader(f))
    if not rows or "subject_id" not in rows[0]:
        raise ValueError(f"{path}: a CSV with a header row naming subject_id (and any of "
                         f"{', '.join(SUBJECT_FIELDS[1:])})")
    unknown = set(rows[0]) - set(SUBJECT_FIELDS)
    if unknown:
        raise ValueError(f"{path}: unknown column(s) {', '.join(sorted(unknown))}; the columns "
                         f"are {', '.join(SUBJECT_FIELDS)}")
    return {r["subject_id"]: {k: (v or "").strip() for k, v in r.items() if k != "subject_id"}
            for r in rows}


def _parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(
        prog="exotrial-export", description="Export recorded sessions: one file (csv: one "
        "folder) per session. PATH... are session, subject or study folders.")
    add_version(ap)
    ap.add_argument("paths", nargs="+", metavar="SESSION_OR_STUDY")
    ap.add_argument("--to", required=True, choices=("nwb", "mat", "csv"), help="the format")
    ap.add_argument("--out", required=True, help="output folder (created if missing)")
    ap.add_argument("--overwrite", action="store_true", help="replace earlier exports")
    ap.add_argument("--subjects", help="CSV of subject_id, age (ISO 8601, e.g. P23Y), sex "
                    "(M/F/U/O), species, description: written into NWB's Subject")
    ap.add_argument("--experimenter", default="", help='NWB experimenter, "Last, First"')
    ap.add_argument("--institution", default="", help="NWB institution")
    return ap


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    args = _parser().parse_args(argv)
    from ..export import ExportError, Metadata, export_session

    try:
        subjects = read_subjects(Path(args.subjects)) if args.subjects else {}
        folders = find_sessions(args.paths)
    except (OSError, ValueError, StorageError) as e:
        print(f"exotrial-export: {e}", file=sys.stderr)
        return EXIT_USAGE if isinstance(e, ValueError | OSError) else EXIT_INVALID
    meta = Metadata(subjects, args.experimenter, args.institution)
    t0, written, failed = time.perf_counter(), [], []
    sessions = []
    for folder in folders:
        try:
            sessions.append(read_session(folder))
        except StorageError as e:
            failed.append(str(e))
    total = sum(len(rs.entries) for rs in sessions)
    bar = Progress(total, "trial", f"export {args.to}")
    done = [0]

    def step(st) -> None:
        done[0] += 1
        bar.step(f"{done[0]}/{total} {st.file} {st.status}")

    try:
        for rs in sessions:
            try:
                path = export_session(rs, args.to, Path(args.out), step, meta, args.overwrite)
            except (ExportError, StorageError, OSError) as e:
                failed.append(str(e))
                continue
            written.append(path)
            bar.note(f"{rs.folder} -> {path}")
            for st in rs.trials:
                if st.trial is None:
                    bar.note(f"  left out {st.file}: {st.problem}")
            if args.to == "nwb" and "age" not in subjects.get(rs.subject, {}):
                bar.note(f"  subject {rs.subject}: no age given (--subjects), written as "
                         "'P18Y/' (an adult)")
    finally:
        bar.close()
    for f in failed:
        print(f"exotrial-export: not exported: {f}", file=sys.stderr)
    print(f"{len(written)} of {len(folders)} sessions exported as {args.to} in "
          f"{time.perf_counter() - t0:.1f} s -> {args.out}")
    return EXIT_OK if written and not failed else EXIT_INVALID


if __name__ == "__main__":
    sys.exit(main())
