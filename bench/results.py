"""``build/bench/results.json``: every part's figures in one file, keyed by part.

Each benchmark writes its own ``build/bench/<part>.json`` (design, codegen, firmware, cortex-m4,
hil, hil-sim); :func:`merge` reads them all and writes their union, ``{part: figures}`` with the
parts in name order. A part file that is not a JSON object is an error naming the file, and
nothing is written.
"""

from __future__ import annotations

import json
from pathlib import Path

from codegen.files import write_json

RESULTS = "results.json"


class BenchResultError(ValueError):
    """A part file is missing, unreadable or not a JSON object; the message names the file."""


def read_parts(bench_dir: Path) -> dict[str, dict]:
    """``{part: figures}`` of every ``*.json`` in ``bench_dir`` but results.json itself."""
    parts = {}
    for path in sorted(Path(bench_dir).glob("*.json")):
        if path.name == RESULTS:
            continue
        try:
            doc = json.loads(path.read_text(encoding="utf-8"))
        except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
            raise BenchResultError(f"{path}: cannot read the part's figures: {exc}") from exc
        if not isinstance(doc, dict):
            raise BenchResultError(f"{path}: must hold a JSON object, holds "
                                   f"{type(doc).__name__}")
        parts[path.stem] = doc
    if not parts:
        raise BenchResultError(f"{bench_dir}: no part figures (*.json); run `make bench`")
    return parts


def merge(bench_dir: Path, require: tuple[str, ...] = ()) -> tuple[Path, dict[str, dict]]:
    """Write ``bench_dir/results.json`` from the part files; ``require``: parts that must exist.

    Returns the path written and the merged figures.
    """
    parts = read_parts(bench_dir)
    missing = [p for p in require if p not in parts]
    if missing:
        raise BenchResultError(f"{bench_dir}: no figures of part(s) {', '.join(missing)} "
                               f"(expected {', '.join(f'{p}.json' for p in missing)})")
    return write_json(Path(bench_dir) / RESULTS, parts, indent=2), parts
