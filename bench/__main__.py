"""``python -m bench merge [--dir build/bench] [--require PART ...]``: build/bench/results.json.

The parts are run by their own commands (``python -m bench.design``, ``bench.codegen``,
``bench.sim``, ``bench.bus`` and the firmware make targets; ``make bench`` runs them all); this
merges what they wrote. Exit codes: 0 written, 2 a part file is missing or not a JSON object
(nothing written).
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from bench.results import BenchResultError, merge

DEFAULT_DIR = Path(__file__).resolve().parent.parent / "build" / "bench"


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m bench", description=__doc__.split("\n")[0])
    sub = p.add_subparsers(dest="command", required=True)
    m = sub.add_parser("merge", help="merge build/bench/<part>.json into results.json")
    m.add_argument("--dir", type=Path, default=DEFAULT_DIR, metavar="DIR",
                   help="folder of the part files (default build/bench)")
    m.add_argument("--require", nargs="*", default=(), metavar="PART",
                   help="parts that must be present (e.g. design codegen hil)")
    m.add_argument("--quiet", action="store_true", help="do not print the merged figures")
    args = p.parse_args(argv)
    try:
        path, parts = merge(args.dir, tuple(args.require))
    except BenchResultError as exc:
        print(f"python -m bench merge: error: {exc}", file=sys.stderr)
        return 2
    if not args.quiet:
        print(json.dumps(parts, indent=2))
    print(f"{path}: {len(parts)} parts ({', '.join(parts)})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
