"""``python -m bench.firmware``: build/bench/firmware.json from callgrind and GCC call graphs.

Run by ``make bench-firmware`` on ``fw-bench`` (bench/firmware/fw_bench.c).

Instructions per call of a function f are its inclusive cost summed over every call site,
divided by the number of calls::

    Ir_per_call(f) = Σ_sites inclusive_Ir(site → f) / Σ_sites calls(site → f)

read from the ``cfn=`` / ``calls=`` records of the callgrind output file (format: valgrind manual,
"Callgrind Format Specification").

Worst-case stack of an entry point r, from the ``-fcallgraph-info=su`` files of the core and the
codec (every frame must be ``static``; recursion is refused)::

    stack(r) = frame(r) + max_{r → g} stack(g)

The port's HAL functions (``hal_*``) are outside the core and counted as 0.
"""

from __future__ import annotations

import argparse
import json
import re
import subprocess
import sys
from pathlib import Path

from codegen.files import write_json

FUNCTIONS = ("ctrl_step", "sched_step", "ecu_on_frame", "ecu_on_tick")
STACK_ROOTS = ("ctrl_step", "ecu_on_frame", "ecu_on_tick", "ecu_on_idle")
_NAME = re.compile(r"^\((\d+)\)(?: (.*))?$")
_NODE = re.compile(r'node: \{ title: "([^"]+)" label: "([^"]*)"')
_EDGE = re.compile(r'edge: \{ sourcename: "([^"]+)" targetname: "([^"]+)"')
_FRAME = re.compile(r"\\n(\d+) bytes \(([^)]*)\)")


def _resolve(spec: str, names: dict[str, str]) -> str:
    """Name of a possibly compressed ``(id) name`` / ``(id)`` specification."""
    m = _NAME.match(spec.strip())
    if not m:
        return spec.strip()
    ident, name = m.groups()
    if name is not None:
        names[ident] = name
        return name
    if ident not in names:
        raise ValueError(f"callgrind: compressed name ({ident}) used before its definition")
    return names[ident]


def inclusive_costs(text: str) -> dict[str, tuple[int, int]]:
    """{function: (calls, inclusive Ir)} over all call sites in a callgrind file."""
    if not re.search(r"^events:\s*Ir\b", text, re.M):
        raise ValueError("callgrind: expected an 'events: Ir' profile")
    names: dict[str, str] = {}
    totals: dict[str, list[int]] = {}
    callee = None
    pending = None
    for line in text.splitlines():
        if line.startswith("fn="):
            _resolve(line[3:], names)
        elif line.startswith("cfn="):
            callee = _resolve(line[4:], names)
        elif line.startswith("calls="):
            pending = (callee, int(line[6:].split()[0]))
        elif pending is not None and line[:1] in "+-*0123456789":
            parts = line.split()
            name, calls = pending
            entry = totals.setdefault(name, [0, 0])
            entry[0] += calls
            entry[1] += int(parts[1]) if len(parts) > 1 else 0
            pending = None
    return {name: (c, ir) for name, (c, ir) in totals.items()}


def _function(title: str) -> str:
    """``file:line:col:name`` or ``file:name`` or ``name`` → ``name``."""
    return title.rsplit(":", 1)[-1]


def call_graph(texts: list[str]) -> tuple[dict[str, int], dict[str, set[str]]]:
    """Frame sizes and call edges from GCC ``.ci`` (VCG) files. A ``dynamic,bounded`` frame
    counts with the bound GCC gives; an unbounded ``dynamic`` frame is refused."""
    frames: dict[str, int] = {}
    edges: dict[str, set[str]] = {}
    for text in texts:
        for title, label in _NODE.findall(text):
            m = _FRAME.search(label)
            if m is None:
                continue  # a function defined elsewhere
            if m.group(2) not in ("static", "dynamic,bounded"):
                raise ValueError(f"stack: {_function(title)} has a {m.group(2)} frame")
            frames[_function(title)] = int(m.group(1))
        for source, target in _EDGE.findall(text):
            edges.setdefault(_function(source), set()).add(_function(target))
    return frames, edges


def worst_stack(root: str, frames: dict[str, int], edges: dict[str, set[str]]
                ) -> tuple[int, list[str]]:
    """(bytes, deepest call chain) from ``root``; ``hal_*`` count 0, anything else unknown fails."""
    memo: dict[str, tuple[int, list[str]]] = {}

    def visit(fn: str, active: tuple[str, ...]) -> tuple[int, list[str]]:
        if fn in active:
            raise ValueError(f"stack: recursion {' -> '.join((*active, fn))}")
        if fn.startswith("hal_"):
            return 0, []
        if fn not in frames:
            raise ValueError(f"stack: no frame size for {fn} (called from {active[-1]})")
        if fn not in memo:
            deepest = max((visit(g, (*active, fn)) for g in edges.get(fn, ())),
                          default=(0, []))
            memo[fn] = (frames[fn] + deepest[0], [fn, *deepest[1]])
        return memo[fn]

    return visit(root, ())


def tool_version(cmd: list[str]) -> str:
    """First line of ``cmd``'s output, or 'unknown'."""
    try:
        out = subprocess.run(cmd, capture_output=True, text=True, check=False).stdout
    except OSError:
        return "unknown"
    return out.splitlines()[0].strip() if out else "unknown"


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m bench.firmware",
                                description=__doc__.splitlines()[0])
    p.add_argument("--callgrind", type=Path, required=True, help="callgrind.out file of fw-bench")
    p.add_argument("--meta", type=Path, required=True, help="JSON fw-bench wrote")
    p.add_argument("--golden", type=Path, required=True, help="golden.json of fw-tests")
    p.add_argument("--callgraph", type=Path, nargs="+", required=True,
                   help=".ci files of gcc -fcallgraph-info=su for the core and the codec")
    p.add_argument("--out", type=Path, required=True)
    args = p.parse_args(argv)
    try:
        costs = inclusive_costs(args.callgrind.read_text())
        meta = json.loads(args.meta.read_text())
        golden = json.loads(args.golden.read_text())
        frames, edges = call_graph([path.read_text() for path in args.callgraph])
        stacks = {root: worst_stack(root, frames, edges) for root in STACK_ROOTS}
    except (OSError, ValueError) as exc:
        print(f"bench.firmware: {exc}", file=sys.stderr)
        return 1
    missing = [f for f in FUNCTIONS if f not in costs or costs[f][0] == 0]
    if missing:
        print(f"bench.firmware: no calls of {', '.join(missing)} in {args.callgrind} "
              "(inlined or not run?)", file=sys.stderr)
        return 1
    per_call = {f: round(costs[f][1] / costs[f][0], 1) for f in FUNCTIONS}
    report = {
        "part": "firmware",
        "host_instructions_per_call": per_call,
        "calls": {f: costs[f][0] for f in FUNCTIONS},
        "controller": {"nx": meta["nx"], "ny": meta["ny"]},
        "host_stack_bytes": {root: b for root, (b, _) in stacks.items()},
        "host_stack_deepest_chain": {root: chain for root, (_, chain) in stacks.items()},
        "golden_max_float_error_N": golden["max_float_error_N"],
        "golden_float_bound_N": golden["float_bound_N"],
        "golden_runs": golden["runs"],
        "method": "valgrind --tool=callgrind on fw-bench (gcc -O2, x86-64 host, mock HAL); "
                  "inclusive Ir per call averaged over all calls. Stack: gcc -O2 "
                  "-fcallgraph-info=su frames summed along the deepest call chain, HAL "
                  "functions excluded",
        "tools": {"valgrind": tool_version(["valgrind", "--version"]),
                  "cc": tool_version(["gcc", "--version"])},
    }
    write_json(args.out, report, indent=2)
    print(f"{args.out}: " + ", ".join(f"{f} {v:.0f} instructions" for f, v in per_call.items())
          + "; stack " + ", ".join(f"{r} {b} B" for r, (b, _) in stacks.items()))
    return 0


if __name__ == "__main__":
    sys.exit(main())
