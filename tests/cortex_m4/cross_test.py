"""The cross-test: the control core on an emulated Cortex-M4 against its host build, bit for bit.

usage: python -m tests.cortex_m4.cross_test --qemu QEMU --timeout S --target ELF --host EXE
           --out DIR --golden-dir DIR [--integer-only ELF]... [--target-checks ELF]
           [--unit-tests ELF --float-bound-N B]

In order: each ``--integer-only`` image must contain no floating-point instruction;
``--target-checks`` (startup, SysTick) and ``--unit-tests`` (tests/firmware's runner: every unit
suite and the golden runner, built for the target) run on QEMU and count their own checks; then
both builds of ``cross_harness.c`` run every golden CSV in ``--golden-dir``, each checking its
forces against the golden ``force_raw`` column and writing one output line per row (force and
every frame the ECU sent, hex), and the two output files must agree section by section (one
section per golden file). A QEMU run must end by itself through semihosting. Prints
``N passed, N failed``; exit 0 only when nothing failed, 2 on bad arguments.
"""

from __future__ import annotations

import argparse
import re
import subprocess
import sys
from pathlib import Path

from tests.cortex_m4.qemu_run import QemuError, find_qemu, run_qemu


def sections(text: str) -> dict[str, list[str]]:
    """Split harness output into ``{golden path: row lines}`` at its ``# path`` header lines."""
    result: dict[str, list[str]] = {}
    current: list[str] | None = None
    for line in text.splitlines():
        if line.startswith("# "):
            current = result.setdefault(line[2:], [])
        elif current is None:
            raise ValueError(f"harness output: row line before any '# file' header: {line!r}")
        else:
            current.append(line)
    return result


def first_difference(host: list[str], target: list[str]) -> str | None:
    """None when equal, else a description of the first differing row."""
    for row, (h, t) in enumerate(zip(host, target, strict=False)):
        if h != t:
            return f"row {row}: host {h!r} != target {t!r}"
    if len(host) != len(target):
        return f"host has {len(host)} rows, target {len(target)}"
    return None


def compare(host_text: str, target_text: str, goldens: list[str]) -> list[tuple[bool, str]]:
    """One (passed, message) per golden file: its section equal in both outputs."""
    host, target = sections(host_text), sections(target_text)
    checks = []
    for golden in goldens:
        if golden not in host or golden not in target:
            missing = "host" if golden not in host else "target"
            checks.append((False, f"{golden}: no output from the {missing} run"))
            continue
        diff = first_difference(host[golden], target[golden])
        rows = len(host[golden])
        checks.append((diff is None, f"{golden}: target output equals host output bit for bit "
                                     f"({rows} rows)" + ("" if diff is None else f"; {diff}")))
    return checks


# VFP/FPv4 mnemonics all start with v (vadd.f32, vldr, vmov, vcvt, vpush, vmrs, ...); no other
# ARMv7E-M instruction does.
VFP_INSTRUCTION = re.compile(r"^\s*[0-9a-f]+:\s+(?:[0-9a-f]{4} ?)+\s+(v[a-z0-9.]+)\b")


def float_instructions(disassembly: str) -> list[str]:
    """Lines of ``objdump -d`` output that are floating-point (VFP) instructions."""
    return [line.strip() for line in disassembly.splitlines() if VFP_INSTRUCTION.match(line)]


SUMMARY = re.compile(r"^(\d+) passed, (\d+) failed$", re.MULTILINE)


def harness_counts(output: str) -> tuple[int, int] | None:
    """(passed, failed) from the harness's final summary line, None when it printed none."""
    found = SUMMARY.findall(output)
    return (int(found[-1][0]), int(found[-1][1])) if found else None


def judge(what: str, returncode: int | None, stdout: str, timeout_s: float
          ) -> tuple[int, int, list[tuple[bool, str]]]:
    """Counts of a QEMU image's own checks, plus a failed check when it did not end cleanly.

    A run that was killed by the timeout, printed no summary, or whose exit status disagrees with
    its summary (a fault handler's exit, say) is one failure on top of what it reported.
    """
    counts = harness_counts(stdout)
    passed, failed = counts if counts is not None else (0, 0)
    if returncode is None:
        return passed, failed, [(False, f"{what} did not exit within {timeout_s:g} s "
                                        "(killed by the timeout guard)")]
    if counts is None or (returncode != 0) != (failed > 0):
        return passed, failed, [(False, f"{what} (QEMU mps2-an386) exit status {returncode} "
                                        "without a consistent summary line")]
    return passed, failed, []


def echo(prefix: str, text: str) -> None:
    for line in text.splitlines():
        print(f"{prefix} | {line}")


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m tests.cortex_m4.cross_test",
                                     description=__doc__.splitlines()[0])
    parser.add_argument("--qemu", default="qemu-system-arm")
    parser.add_argument("--timeout", type=float, default=120.0, help="seconds per QEMU run")
    parser.add_argument("--target", required=True, help="cross-harness.elf (mps2-an386)")
    parser.add_argument("--host", required=True, help="host build of the harness")
    parser.add_argument("--out", required=True, help="directory for the two outputs")
    parser.add_argument("--golden-dir", required=True)
    parser.add_argument("--target-checks", help="target-checks.elf: startup and SysTick on QEMU")
    parser.add_argument("--unit-tests", metavar="ELF",
                        help="tests/firmware's runner built for QEMU (unit-tests.elf)")
    parser.add_argument("--float-bound-N", type=float,
                        help="|fixed - float| bound passed to --unit-tests with the golden files")
    parser.add_argument("--integer-only", metavar="ELF", action="append", default=[],
                        help="image that must contain no floating-point instruction (the ECU); "
                             "repeatable")
    parser.add_argument("--objdump", default="arm-none-eabi-objdump")
    args = parser.parse_args(argv)

    goldens = sorted(str(p) for p in Path(args.golden_dir).glob("*.csv"))
    if not goldens:
        print(f"cross-test: --golden-dir {args.golden_dir}: no *.csv golden files "
              "(run `make golden`)", file=sys.stderr)
        return 2
    named = [(args.target, "--target"), (args.host, "--host"),
             (args.target_checks, "--target-checks"), (args.unit_tests, "--unit-tests")]
    if args.unit_tests is not None and (args.float_bound_N is None or
                                        not args.float_bound_N >= 0.0):
        print("cross-test: --unit-tests needs --float-bound-N, a non-negative number of newtons",
              file=sys.stderr)
        return 2
    for path, what in named + [(elf, "--integer-only") for elf in args.integer_only]:
        if path is not None and not Path(path).is_file():
            print(f"cross-test: {what} {path}: no such file", file=sys.stderr)
            return 2
    try:
        qemu = find_qemu(args.qemu)
    except QemuError as error:
        print(f"cross-test: {error}", file=sys.stderr)
        return 2

    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    host_out, target_out = out / "host.txt", out / "target.txt"
    for stale in (host_out, target_out):
        stale.unlink(missing_ok=True)

    checks: list[tuple[bool, str]] = []
    passed = failed = 0
    for elf in args.integer_only:
        disassembly = subprocess.run([args.objdump, "-d", elf], capture_output=True, text=True,
                                     check=True).stdout
        found = float_instructions(disassembly)
        checks.append((not found, f"{elf}: no floating-point instruction" +
                       ("" if not found else f"; found {len(found)}, first: {found[0]}")))
    if args.target_checks is not None:
        try:
            # icount: virtual time follows the instruction count, so SysTick is deterministic.
            run = run_qemu(qemu, args.target_checks, ["target-checks"], args.timeout,
                           ["-icount", "shift=0"])
        except QemuError as error:
            print(f"cross-test: {error}", file=sys.stderr)
            return 2
        echo("checks", run.stdout + run.stderr)
        p, f, check = judge("target-checks", run.returncode, run.stdout, args.timeout)
        passed, failed = passed + p, failed + f
        checks += check

    if args.unit_tests is not None:
        try:
            run = run_qemu(qemu, args.unit_tests,
                           ["fw-tests", "--float-bound-N", f"{args.float_bound_N:g}", *goldens],
                           args.timeout)
        except QemuError as error:
            print(f"cross-test: {error}", file=sys.stderr)
            return 2
        echo("units ", run.stdout + run.stderr)
        p, f, check = judge("unit tests on the target", run.returncode, run.stdout, args.timeout)
        passed, failed = passed + p, failed + f
        checks += check

    host = subprocess.run([args.host, str(host_out), *goldens], capture_output=True, text=True,
                          check=False)
    echo("host  ", host.stdout + host.stderr)
    checks.append((host.returncode == 0, f"host harness exit status {host.returncode}"))

    try:
        target = run_qemu(qemu, args.target, ["cross-harness", str(target_out), *goldens],
                          args.timeout)
    except QemuError as error:
        print(f"cross-test: {error}", file=sys.stderr)
        return 2
    echo("target", target.stdout + target.stderr)
    # The target's own checks (forces against the golden column, frame path) count one by one.
    p, f, check = judge("target harness", target.returncode, target.stdout, args.timeout)
    passed, failed = passed + p, failed + f
    checks += check

    if host_out.is_file() and target_out.is_file():
        checks += compare(host_out.read_text(), target_out.read_text(), goldens)
    else:
        checks.append((False, "an output file is missing: " +
                       ", ".join(str(p) for p in (host_out, target_out) if not p.is_file())))

    for ok, message in checks:
        print(f"{'ok  ' if ok else 'FAIL'} {message}")
    failed += sum(1 for ok, _ in checks if not ok)
    passed += sum(1 for ok, _ in checks if ok)
    print(f"{passed} passed, {failed} failed")
    return 0 if failed == 0 else 1


if __name__ == "__main__":
    sys.exit(main())
