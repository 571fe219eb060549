"""`exotrial-init DIR`: a study folder with editable copies of the bundled protocols and rigs.

Writes ``DIR/protocols/*.yaml`` (with the JSON Schema beside them, so editors with the YAML
language server complete and check as you type), ``DIR/rigs/*.yaml`` and the simulated drives'
EDS files they name (``DIR/eds/*.eds``). Never overwrites: a
file that is already there is left as it is and named in the output.
"""

from __future__ import annotations

import argparse
import shutil
import sys
from pathlib import Path

from ..protocol.bundled import KINDS, bundled_dir
from ..provenance import add_version
from ._common import EXIT_INVALID, EXIT_OK


def init_study(folder: Path) -> tuple[list[Path], list[Path]]:
    """Copy the bundled files into ``folder``; return (written, left as they were)."""
    written, kept = [], []
    # the simulated drives' EDS files too: a rig file names its EDS relative to itself
    sources = [(kind, bundled_dir(kind)) for kind in KINDS]
    sources.append(("eds", bundled_dir("rigs").parent / "eds"))
    for kind, src_dir in sources:
        dest = folder / kind
        dest.mkdir(parents=True, exist_ok=True)
        for src in sorted(src_dir.iterdir()):
            if src.suffix not in (".yaml", ".json", ".eds", ".dbc"):
                continue
            target = dest / src.name
            if target.exists():
                kept.append(target)
            else:
                shutil.copyfile(src, target)
                written.append(target)
    return written, kept


def main(argv: list[str] | None = None) -> int:
    ap = add_version(argparse.ArgumentParser(prog="exotrial-init",
                                             description=__doc__.splitlines()[0]))
    ap.add_argument("folder", help="study folder to create or complete")
    args = ap.parse_args(argv)
    folder = Path(args.folder)
    try:
        written, kept = init_study(folder)
    except OSError as e:
        print(f"exotrial-init: cannot write into {folder}: {e.strerror}", file=sys.stderr)
        return EXIT_INVALID
    for p in written:
        print(f"wrote {p}")
    for p in kept:
        print(f"kept  {p} (already there, not overwritten)")
    print(f"edit {folder / 'protocols'} and {folder / 'rigs'}, then e.g.: exotrial-run "
          f"--protocol {folder / 'protocols' / 'demo.yaml'} --rig {folder / 'rigs' / 'sim.yaml'}")
    return EXIT_OK


if __name__ == "__main__":
    sys.exit(main())
