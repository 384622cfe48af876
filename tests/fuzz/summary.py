"""Summarise a libFuzzer run (tests/fuzz/fuzz.mk) as JSON; exit 1 when it found a crash, ended
abnormally or ran fewer executions than required. ``--combine`` merges the runs' summaries.

Reads libFuzzer's ``-print_final_stats=1`` lines (``stat::number_of_executed_units``, ...), its
last ``cov:``/``ft:`` status line and the crash artefacts it wrote.
"""

from __future__ import annotations

import argparse
import json
import re
import sys
from pathlib import Path

from codegen.files import write_json


def summarise(log: str, status: int, crash_files: list[str], min_execs: int) -> dict:
    """The run's figures and verdict from its log text, exit status and artefact names."""
    stats = {k: float(v) for k, v in re.findall(r"^stat::(\w+):\s+([\d.]+)", log, re.M)}
    coverage = re.findall(r"cov: (\d+) ft: (\d+) corp: (\d+)/", log)
    execs = int(stats.get("number_of_executed_units", 0))
    seconds = re.findall(r"^Done \d+ runs in (\d+) second", log, re.M)
    doc = {
        "executions": execs,
        "exec_per_s": int(stats.get("average_exec_per_sec", 0)),
        "seconds": int(seconds[-1]) if seconds else None,
        "crashes": len(crash_files),
        "crash_files": crash_files,
        "coverage_edges": int(coverage[-1][0]) if coverage else None,
        "coverage_features": int(coverage[-1][1]) if coverage else None,
        "corpus_units": int(coverage[-1][2]) if coverage else None,
        "new_units": int(stats.get("new_units_added", 0)),
        "peak_rss_mb": int(stats.get("peak_rss_mb", 0)),
        "libfuzzer_exit_status": status,
        "min_executions": min_execs,
    }
    problems = []
    if crash_files or status != 0:
        problems.append(f"{len(crash_files)} crash(es), libFuzzer exit status {status}")
    if execs < min_execs:
        problems.append(f"{execs} executions, fewer than the {min_execs} required")
    doc["passed"] = not problems
    doc["problems"] = problems
    return doc


def combine(paths: list[Path]) -> dict:
    """One document of several runs' summaries: totals, and each run under its name."""
    runs = {path.stem.removesuffix("-summary"): json.loads(path.read_text()) for path in paths}
    return {"executions": sum(r["executions"] for r in runs.values()),
            "crashes": sum(r["crashes"] for r in runs.values()),
            "passed": all(r["passed"] for r in runs.values()),
            "runs": runs}


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--log", type=Path)
    p.add_argument("--status", type=Path, help="file with libFuzzer's exit status")
    p.add_argument("--crashes", type=Path, help="directory of crash artefacts")
    p.add_argument("--min-execs", type=int)
    p.add_argument("--combine", type=Path, nargs="+", metavar="SUMMARY",
                   help="instead: merge these run summaries into --out")
    p.add_argument("--out", type=Path, required=True)
    args = p.parse_args(argv)
    if args.combine:
        doc = combine(args.combine)
        write_json(args.out, doc)
        print(f"fuzz: {doc['executions']} executions, {doc['crashes']} crashes in "
              f"{len(doc['runs'])} runs -> {args.out}")
        return 0 if doc["passed"] else 1
    if None in (args.log, args.status, args.crashes, args.min_execs):
        p.error("--log, --status, --crashes and --min-execs are required for one run")
    crashes = sorted(str(f) for f in args.crashes.glob("*") if f.is_file())
    doc = summarise(args.log.read_text(errors="replace"), int(args.status.read_text().strip()),
                    crashes, args.min_execs)
    write_json(args.out, doc)
    print(f"fuzz: {doc['executions']} executions ({doc['exec_per_s']}/s), {doc['crashes']} "
          f"crashes, coverage {doc['coverage_edges']} edges -> {args.out}")
    for problem in doc["problems"]:
        print(f"fuzz: FAILED: {problem}; log {args.log}", file=sys.stderr)
    return 0 if doc["passed"] else 1


if __name__ == "__main__":
    sys.exit(main())
