"""Size of the STM32F407 ECU image and instructions per control step on the emulated Cortex-M4.

usage: python -m tests.cortex_m4.bench_cross --ecu ELF --target ELF --golden-dir DIR
           --out JSON --work DIR [--sequence NAME] [--rows N] [--qemu QEMU] [--timeout S]

Size: ``arm-none-eabi-size`` (Berkeley) of the ECU image: flash = text + data (the .data load
image lives in flash), RAM = data + bss (bss includes the stack reserved by the linker script).

Instructions: the first ``--rows`` rows of one golden sequence go through the cross-test harness
on QEMU mps2-an386 with ``-singlestep -d exec,nochain``: every executed instruction is its own
translation block and is logged once, so the log is the exact instruction trace. The count of a
call of f runs from the instruction at f's entry up to, not including, the first instruction
at the return address of the bl/blx that called it (callees included)::

    n(call) = #{trace lines from pc == f.start until pc == call site + its size}

QEMU is not cycle accurate, so these are instructions, not cycles (on the part, cycles exceed
instructions by the multiply/branch/flash wait-state costs).

Stack: an untraced run of the harness over every golden file reports the deepest stack use it saw
(the free stack is painted at start and scanned at exit); harness frames are included, so it
bounds what the core needs below the ECU image's 4 KiB stack.
"""

from __future__ import annotations

import argparse
import re
import statistics
import subprocess
import sys
from bisect import bisect_right
from collections import Counter
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

from codegen.files import write_json, write_text_atomic
from tests.cortex_m4.qemu_run import QemuError, find_qemu, run_qemu

FUNCTIONS = ("ctrl_step", "ecu_on_frame", "ecu_on_tick")
STACK_HIGH_WATER = re.compile(r"^stack high-water (\d+) bytes$", re.MULTILINE)
TRACE_PC = re.compile(r"^Trace \d+: \S+ \[[0-9a-f]+/([0-9a-f]+)/")
FLASH_CAPACITY = 1024 * 1024
RAM_CAPACITY = 128 * 1024


@dataclass(frozen=True)
class Symbol:
    name: str
    start: int
    size: int


def function_symbols(nm: str, elf: str) -> list[Symbol]:
    """Text symbols of ``elf`` with their sizes, sorted by address (thumb bit cleared)."""
    out = subprocess.run([nm, "-S", "--defined-only", elf], capture_output=True, text=True,
                         check=True).stdout
    symbols = []
    for line in out.splitlines():
        parts = line.split()
        if len(parts) == 4 and parts[2] in "tTwW":
            symbols.append(Symbol(parts[3], int(parts[0], 16) & ~1, int(parts[1], 16)))
    return sorted(symbols, key=lambda s: s.start)


OBJDUMP_LINE = re.compile(r"^\s*([0-9a-f]+):\s+((?:[0-9a-f]{4} ?)+)\s+(\S+)")


def call_sites(objdump: str, elf: str) -> dict[int, int]:
    """{address of a bl/blx: its return address} from the disassembly of ``elf``."""
    out = subprocess.run([objdump, "-d", elf], capture_output=True, text=True, check=True).stdout
    sites = {}
    for line in out.splitlines():
        m = OBJDUMP_LINE.match(line)
        if m and m.group(3) in ("bl", "blx"):
            size = 2 * len(m.group(2).split())
            sites[int(m.group(1), 16)] = int(m.group(1), 16) + size
    return sites


@dataclass
class CallCounts:
    per_call: dict[str, list[int]]                   # instructions of each call, in order
    by_function: dict[str, Counter[str]] = field(default_factory=dict)  # where they were spent


def count_calls(trace_pcs: list[int], entries: dict[int, str], sites: dict[int, int],
                owner: Callable[[int], str] | None = None) -> CallCounts:
    """Instructions of every call of the functions ``entries`` ({start address: name}).

    A call starts at the entry instruction and ends before the instruction at the return
    address of the bl/blx executed just before it; a function reached any other way (a tail
    call, a jump) cannot be attributed and is an error. With ``owner`` (address → function
    name) the instructions are also summed by the function they belong to.
    """
    open_calls: dict[str, tuple[int, int]] = {}   # name -> (return address, count so far)
    result = CallCounts({n: [] for n in entries.values()},
                        {n: Counter() for n in entries.values()})
    previous = None
    for pc in trace_pcs:
        for name, (return_pc, n) in list(open_calls.items()):
            if pc == return_pc:
                result.per_call[name].append(n)
                del open_calls[name]
            else:
                open_calls[name] = (return_pc, n + 1)
                if owner is not None:
                    result.by_function[name][owner(pc)] += 1
        name = entries.get(pc)
        if name is not None and name not in open_calls:
            if previous not in sites:
                where = "the start" if previous is None else f"{previous:#x}"
                raise ValueError(f"{name} entered from {where}, not by bl/blx (tail call?)")
            open_calls[name] = (sites[previous], 1)
            if owner is not None:
                result.by_function[name][owner(pc)] += 1
        previous = pc
    if open_calls:
        raise ValueError(f"the trace ends inside {', '.join(open_calls)}")
    return result


def owner_of(symbols: list[Symbol]) -> Callable[[int], str]:
    """Address → name of the function symbol at or below it (symbols sorted by address)."""
    starts = [s.start for s in symbols]

    def owner(pc: int) -> str:
        i = bisect_right(starts, pc) - 1
        return symbols[i].name if i >= 0 else "?"
    return owner


def read_trace(path: Path) -> list[int]:
    pcs = []
    with path.open() as trace:
        for line in trace:
            m = TRACE_PC.match(line)
            if m:
                pcs.append(int(m.group(1), 16))
    return pcs


def image_size(size_tool: str, elf: str) -> dict[str, int]:
    """Berkeley sizes, flash/RAM use and the reserved stack (SysV ``.stack``) of ``elf``."""
    berkeley = subprocess.run([size_tool, elf], capture_output=True, text=True,
                              check=True).stdout
    text, data, bss = (int(v) for v in berkeley.splitlines()[1].split()[:3])
    sysv = subprocess.run([size_tool, "-A", elf], capture_output=True, text=True,
                          check=True).stdout
    stack = next(int(line.split()[1]) for line in sysv.splitlines()
                 if line.startswith(".stack "))
    return {"text": text, "data": data, "bss": bss, "flash_bytes": text + data,
            "ram_bytes": data + bss, "stack_bytes": stack}


def summary(values: list[int]) -> dict[str, float | int]:
    return {"calls": len(values), "min": min(values), "mean": round(statistics.fmean(values), 1),
            "max": max(values)}


def mean_without(per_call: list[int], by_function: Counter[str], part: str) -> float:
    """Mean instructions per call less those spent in functions whose name contains ``part``."""
    spent = sum(c for f, c in by_function.items() if part in f)
    return round((sum(per_call) - spent) / len(per_call), 1)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m tests.cortex_m4.bench_cross",
                                     description=__doc__.splitlines()[0])
    parser.add_argument("--ecu", required=True, help="suspension-ecu.elf (STM32F407)")
    parser.add_argument("--target", required=True, help="cross-harness.elf (mps2-an386)")
    parser.add_argument("--golden-dir", required=True)
    parser.add_argument("--sequence", default="random_road",
                        help="golden file stem to run (default random_road, else the first)")
    parser.add_argument("--rows", type=int, default=200)
    parser.add_argument("--out", required=True)
    parser.add_argument("--work", required=True)
    parser.add_argument("--qemu", default="qemu-system-arm")
    parser.add_argument("--timeout", type=float, default=120.0)
    parser.add_argument("--toolchain-prefix", default="arm-none-eabi-")
    args = parser.parse_args(argv)

    if args.rows < 20:
        print(f"bench-cross: --rows {args.rows}: need at least 20 (two EcuStatus periods)",
              file=sys.stderr)
        return 2
    goldens = sorted(Path(args.golden_dir).glob("*.csv"))
    if not goldens:
        print(f"bench-cross: --golden-dir {args.golden_dir}: no *.csv (run `make golden`)",
              file=sys.stderr)
        return 2
    chosen = next((g for g in goldens if g.stem == args.sequence), goldens[0])
    try:
        qemu = find_qemu(args.qemu)
    except QemuError as error:
        print(f"bench-cross: {error}", file=sys.stderr)
        return 2

    work = Path(args.work)
    work.mkdir(parents=True, exist_ok=True)
    lines = chosen.read_text().splitlines()[: args.rows + 1]
    sequence = work / f"{chosen.stem}-{args.rows}.csv"
    write_text_atomic(sequence, "\n".join(lines) + "\n")
    trace = work / "trace.log"
    result = run_qemu(qemu, args.target, ["cross-harness", str(work / "out.txt"), str(sequence)],
                      args.timeout, ["-singlestep", "-d", "exec,nochain", "-D", str(trace)])
    if result.returncode not in (0, 1):
        print(f"bench-cross: the traced harness run failed (status {result.returncode}):\n"
              f"{result.stdout}{result.stderr}", file=sys.stderr)
        return 1
    try:
        target_symbols = function_symbols(args.toolchain_prefix + "nm", args.target)
        symbols = {s.name: s.start for s in target_symbols}
        missing = [n for n in FUNCTIONS if n not in symbols]
        if missing:
            raise ValueError(f"not in {args.target} (inlined?): {', '.join(missing)}")
        calls = count_calls(read_trace(trace), {symbols[n]: n for n in FUNCTIONS},
                            call_sites(args.toolchain_prefix + "objdump", args.target),
                            owner_of(target_symbols))
        counts = calls.per_call
    except ValueError as error:
        print(f"bench-cross: {error}", file=sys.stderr)
        return 1
    finally:
        trace.unlink(missing_ok=True)
    # One ecu_on_frame and one ecu_on_tick per row; ctrl_step runs bare and inside both.
    rows = len(lines) - 1
    full = run_qemu(qemu, args.target, ["cross-harness", str(work / "out-all.txt"),
                                        *(str(g) for g in goldens)], args.timeout)
    stack = STACK_HIGH_WATER.search(full.stdout)
    if full.returncode not in (0, 1) or stack is None:
        print(f"bench-cross: the harness run over all golden files failed (status "
              f"{full.returncode}) or reported no stack high-water:\n{full.stdout}{full.stderr}",
              file=sys.stderr)
        return 1
    if len(counts["ecu_on_frame"]) != rows or len(counts["ecu_on_tick"]) != rows or \
            len(counts["ctrl_step"]) < rows:
        print(f"bench-cross: expected {rows} calls of ecu_on_frame and ecu_on_tick and at least "
              f"as many of ctrl_step, got " +
              ", ".join(f"{n} {len(counts[n])}" for n in FUNCTIONS), file=sys.stderr)
        return 1

    size = image_size(args.toolchain_prefix + "size", args.ecu)
    code_bytes = {s.name: s.size for s in function_symbols(args.toolchain_prefix + "nm",
                                                            args.target) if s.name in FUNCTIONS}
    qemu_version = subprocess.run([qemu, "--version"], capture_output=True, text=True,
                                  check=False).stdout.splitlines()[0]
    report = {
        "part": "cortex-m4",
        "image": {"elf": args.ecu, "mcu": "STM32F407VG", **size,
                  "flash_capacity_bytes": FLASH_CAPACITY, "ram_capacity_bytes": RAM_CAPACITY},
        "code_bytes": code_bytes,
        "stack_high_water_bytes": int(stack.group(1)),
        "stack_reserved_bytes": size["stack_bytes"],
        # ctrl_step alone; ecu_on_frame (triggered) and ecu_on_tick (periodic) include it, E2E,
        # codec and supervisor; the mock HAL's send is a few instructions of that.
        "target_instructions_per_call": {n: summary(counts[n]) for n in FUNCTIONS},
        # Mean instructions per call spent in each function (the callee itself included).
        "target_instructions_by_function": {
            n: {f: round(c / len(counts[n]), 1) for f, c in calls.by_function[n].most_common()}
            for n in FUNCTIONS},
        # Per call without the E2E CRC's functions (being replaced by a table-driven CRC), and
        # the targets of the per-frame path on this core.
        "target_instructions_excluding_crc": {
            n: mean_without(counts[n], calls.by_function[n], "crc") for n in FUNCTIONS},
        "target_instruction_goals": {"ctrl_step": 300, "ecu_on_frame": 700},
        "sequence": {"file": str(chosen), "rows": rows},
        "method": "QEMU mps2-an386 -singlestep -d exec,nochain: exact executed-instruction trace "
                  "of the cross-test harness (same -Os objects as the ECU image); instructions "
                  "from entry to the return address, callees included. Instructions, not "
                  "cycles.",
        "tools": {"qemu": qemu_version,
                  "cc": subprocess.run([args.toolchain_prefix + "gcc", "--version"],
                                       capture_output=True, text=True,
                                       check=False).stdout.splitlines()[0]},
    }
    out = write_json(args.out, report, indent=2)
    per_call = report["target_instructions_per_call"]
    print(f"{out}: flash {size['flash_bytes']} B, RAM {size['ram_bytes']} B (stack high-water "
          f"{report['stack_high_water_bytes']} of {size['stack_bytes']} B); " +
          ", ".join(f"{n} {per_call[n]['mean']:.0f} instructions "
                    f"({per_call[n]['min']}..{per_call[n]['max']})" for n in FUNCTIONS))
    return 0


if __name__ == "__main__":
    sys.exit(main())
