"""Tests of the Cortex-M4 cross-test and bench scripts (tests/cortex_m4/*.py): the output
comparison must catch any difference, the trace counter must attribute instructions exactly, and
QEMU command lines must refuse arguments the target cannot split."""

from __future__ import annotations

import os
import subprocess
import sys

import pytest

from tests.cortex_m4 import bench_cross, cross_test, qemu_run

HOST = "# a.csv\n0 10 T 200#aa P 200#aa\n1 11 T 200#bb P 200#bb\n# b.csv\n0 -5 T P\n"


def test_identical_outputs_pass():
    checks = cross_test.compare(HOST, HOST, ["a.csv", "b.csv"])
    assert [ok for ok, _ in checks] == [True, True]
    assert "(2 rows)" in checks[0][1]


def test_one_changed_byte_fails_and_names_the_row():
    target = HOST.replace("200#bb P", "200#bc P")
    checks = cross_test.compare(HOST, target, ["a.csv", "b.csv"])
    assert [ok for ok, _ in checks] == [False, True]
    assert "row 1" in checks[0][1]


def test_missing_rows_or_section_fail():
    truncated = "# a.csv\n0 10 T 200#aa P 200#aa\n# b.csv\n0 -5 T P\n"
    assert not cross_test.compare(HOST, truncated, ["a.csv"])[0][0]
    checks = cross_test.compare(HOST, "# a.csv\n", ["b.csv"])
    assert not checks[0][0] and "target" in checks[0][1]


def test_row_before_header_is_an_error():
    with pytest.raises(ValueError, match="before any"):
        cross_test.sections("0 1 T P\n")


@pytest.mark.parametrize(("returncode", "stdout", "expected"), [
    (0, "ok   x\n3 passed, 0 failed\n", (3, 0, 0)),
    (1, "FAIL x\n2 passed, 1 failed\n", (2, 1, 0)),
    (70, "FAIL: HardFault on the target\n", (0, 0, 1)),     # fault handler, no summary
    (0, "2 passed, 1 failed\n", (2, 1, 1)),                  # status disagrees with summary
    (None, "", (0, 0, 1)),                                    # timeout guard
])
def test_judge(returncode, stdout, expected):
    passed, failed, extra = cross_test.judge("image", returncode, stdout, 5.0)
    assert (passed, failed, sum(1 for ok, _ in extra if not ok)) == expected


def test_count_calls_nested_and_exact():
    # caller at 0x100: bl f (4 bytes) at 0x104 -> f at 0x200; f calls g with a 2-byte blx at 0x206.
    entries = {0x200: "f", 0x300: "g"}
    sites = {0x104: 0x108, 0x206: 0x208}
    trace = [0x100, 0x104, 0x200, 0x202, 0x204, 0x206, 0x300, 0x302, 0x208, 0x20A, 0x108,
             0x10C, 0x104, 0x200, 0x202, 0x204, 0x206, 0x300, 0x302, 0x208, 0x20A, 0x108]
    names = {0x100: "caller", 0x200: "f", 0x300: "g"}
    counts = bench_cross.count_calls(trace, entries, sites, lambda pc: names[pc & ~0xFF])
    assert counts.per_call == {"f": [8, 8], "g": [2, 2]}
    assert counts.by_function == {"f": {"f": 12, "g": 4}, "g": {"g": 4}}


def test_count_calls_rejects_tail_call_and_unfinished_call():
    with pytest.raises(ValueError, match="tail call"):
        bench_cross.count_calls([0x100, 0x200, 0x202], {0x200: "f"}, {})
    with pytest.raises(ValueError, match="ends inside f"):
        bench_cross.count_calls([0x104, 0x200, 0x202], {0x200: "f"}, {0x104: 0x108})


def test_trace_line_parsing(tmp_path):
    trace = tmp_path / "trace.log"
    trace.write_text("Trace 0: 0x7f67c4000100 [00800408/000000e0/00000110/ff000201] Reset\n"
                     "Linking TBs 0x1 index 0 -> 0x2\n"
                     "Trace 0: 0x7f67c40002c0 [00800408/00000dba/00000110/ff000201] ctrl_step\n")
    assert bench_cross.read_trace(trace) == [0xE0, 0xDBA]


def test_qemu_command_refuses_unsplittable_arguments():
    cmd = qemu_run.qemu_command("qemu-system-arm", "x.elf", ["h", "/tmp/out.txt"])
    assert "enable=on,target=native,arg=h,arg=/tmp/out.txt" in cmd
    assert cmd[cmd.index("-M") + 1] == "mps2-an386"
    for bad in ("a,b", "a b", ""):
        with pytest.raises(qemu_run.QemuError, match="semihosting argument"):
            qemu_run.qemu_command("qemu-system-arm", "x.elf", [bad])


def test_missing_qemu_names_the_packages():
    with pytest.raises(qemu_run.QemuError, match="apt-get install qemu-system-arm"):
        qemu_run.find_qemu("qemu-system-arm-does-not-exist")


FAKE_QEMU = """#!{python}
# Stands in for qemu-system-arm: reads the semihosting arguments like the target does.
import os, sys
config = sys.argv[sys.argv.index("-semihosting-config") + 1]
args = [part[4:] for part in config.split(",") if part.startswith("arg=")]
if args[0] == "target-checks":
    print("ok   startup\\n2 passed, 0 failed")
    sys.exit(0)
if args[0] == "fw-tests":
    assert args[1:3] == ["--float-bound-N", "0.5"], args
    print("ok   suite\\nok   golden\\n2 passed, 0 failed")
    sys.exit(0)
with open(args[1], "w") as out:
    for golden in args[2:]:
        out.write(f"# {{golden}}\\n0 {{os.environ.get('FAKE_FORCE', '7')}} T P\\n")
print("1 passed, 0 failed")
"""

FAKE_HOST = """#!/bin/sh
out=$1; shift
: > "$out"
for golden in "$@"; do printf '# %s\\n0 7 T P\\n' "$golden" >> "$out"; done
echo "1 passed, 0 failed"
"""


@pytest.fixture()
def fakes(tmp_path):
    qemu = tmp_path / "fake-qemu"
    qemu.write_text(FAKE_QEMU.format(python=sys.executable))
    host = tmp_path / "fake-host"
    host.write_text(FAKE_HOST)
    for exe in (qemu, host):
        exe.chmod(0o755)
    golden = tmp_path / "golden"
    golden.mkdir()
    (golden / "a.csv").write_text("defl_raw,acc_raw,force_raw,force_float_N\n1,2,7,0.7\n")
    elf = tmp_path / "image.elf"
    elf.write_bytes(b"")
    return ["--qemu", str(qemu), "--timeout", "30", "--target", str(elf), "--host", str(host),
            "--target-checks", str(elf), "--out", str(tmp_path / "out"),
            "--golden-dir", str(golden)]


def test_main_counts_every_check(fakes, capsys):
    assert cross_test.main(fakes) == 0
    # 2 target checks + 1 harness check + host exit + one comparison
    assert capsys.readouterr().out.splitlines()[-1] == "5 passed, 0 failed"


def test_main_fails_on_a_target_difference(fakes, capsys, monkeypatch):
    monkeypatch.setenv("FAKE_FORCE", "8")
    assert cross_test.main(fakes) == 1
    out = capsys.readouterr().out
    assert "FAIL" in out and "row 0" in out
    assert out.splitlines()[-1] == "4 passed, 1 failed"


def test_main_without_golden_files_is_a_usage_error(fakes, tmp_path):
    empty = tmp_path / "empty"
    empty.mkdir()
    args = fakes[:-1] + [str(empty)]
    assert cross_test.main(args) == 2


def test_float_instructions_found_only_in_vfp_lines():
    listing = ("08000100 <ctrl_step>:\n"
               " 8000100:\te92d 4ff0 \tstmdb\tsp!, {r4, r5, r6, r7, r8, r9, sl, fp, lr}\n"
               " 8000104:\tfb83 0105 \tsmull\tr0, r1, r3, r5\n"
               " 8000108:\tee27 7a87 \tvmul.f32\ts14, s15, s14\n"
               " 800010c:\ted2d 8b02 \tvpush\t{d8}\n")
    found = cross_test.float_instructions(listing)
    assert len(found) == 2 and "vmul.f32" in found[0] and "vpush" in found[1]


# ---- the C harness itself (host build and QEMU build), given by `make cross-test` ----------------

def harness_runners():
    """(id, run(args) -> (status, console)) for each harness build named in the environment."""
    runners = []
    host = os.environ.get("M4_HOST_HARNESS")
    if host:
        def run_host(args):
            done = subprocess.run([host, *args], capture_output=True, text=True, check=False)
            return done.returncode, done.stdout + done.stderr
        runners.append(pytest.param(run_host, id="host"))
    target = os.environ.get("M4_TARGET_HARNESS")
    if target:
        def run_target(args):
            result = qemu_run.run_qemu(qemu_run.find_qemu("qemu-system-arm"), target,
                                       ["cross-harness", *args], 60.0)
            return result.returncode, result.stdout + result.stderr
        runners.append(pytest.param(run_target, id="qemu"))
    if not runners:
        runners.append(pytest.param(None, id="unset", marks=pytest.mark.skip(
            reason="M4_HOST_HARNESS / M4_TARGET_HARNESS not set (make cross-test sets them)")))
    return runners


HEADER = "defl_raw,acc_raw,force_raw,force_float_N\n"


@pytest.mark.parametrize("run", harness_runners())
@pytest.mark.parametrize(("content", "status", "message"), [
    ("defl,acc,force\n1,2,3\n", 2, "bad.csv:1: header must be " + HEADER.strip()),
    (HEADER.strip() + ",extra\n1,2,3,4,5\n", 2, "bad.csv:1: header must be"),
    (HEADER + "0,0,0,0\n40000,0,0,0\n", 2, "bad.csv:3: defl_raw is not an int16"),
    (HEADER + "1,x,0,0\n", 2, "bad.csv:2: acc_raw is not an int16"),
    (HEADER + "1,2\n", 2, "bad.csv:2: force_raw is not an int32"),
    (HEADER + "1,2,3\n", 2, "bad.csv:2: force_float_N is missing"),
    (HEADER + "1,2,3,x\n", 2, "bad.csv:2: force_float_N is not a decimal number"),
    (HEADER + "1,2,3,4,5\n", 2, "bad.csv:2: more than 4 fields"),
    (HEADER, 2, "bad.csv: no data rows"),
    (HEADER + "0,0,1,0.1\n", 1, "FAIL"),     # zero input gives zero force, not 1
])
def test_harness_rejects_bad_golden_files(run, tmp_path, content, status, message):
    golden = tmp_path / "bad.csv"
    golden.write_text(content)
    code, console = run([str(tmp_path / "out.txt"), str(golden)])
    assert code == status, console
    assert message in console


@pytest.mark.parametrize("run", harness_runners())
def test_harness_names_missing_files(run, tmp_path):
    code, console = run([str(tmp_path / "out.txt"), str(tmp_path / "absent.csv")])
    assert code == 2 and "cannot open golden file" in console and "absent.csv" in console
    code, console = run([str(tmp_path / "no" / "out.txt"), str(tmp_path / "absent.csv")])
    assert code == 2 and "cannot create output file" in console


@pytest.mark.parametrize("run", harness_runners())
def test_harness_leaves_no_output_after_bad_input(run, tmp_path):
    good = tmp_path / "good.csv"
    good.write_text(HEADER + "0,0,0,0\n")
    bad = tmp_path / "bad.csv"
    bad.write_text(HEADER + "0,0,0,0\n1,2\n")
    out = tmp_path / "out.txt"
    code, console = run([str(out), str(good), str(bad)])
    assert code == 2 and "bad.csv:3" in console
    assert not out.exists()
    code, _ = run([str(out), str(good)])
    assert code == 0
    lines = out.read_text().splitlines()
    assert lines[0] == f"# {good}" and lines[1].startswith("0 0 T 200#") and len(lines) == 2


def test_main_unit_tests_need_a_float_bound(fakes):
    assert cross_test.main(fakes + ["--unit-tests", fakes[fakes.index("--target") + 1]]) == 2


def test_main_counts_the_unit_test_run(fakes, capsys):
    elf = fakes[fakes.index("--target") + 1]
    assert cross_test.main(fakes + ["--unit-tests", elf, "--float-bound-N", "0.5"]) == 0
    assert capsys.readouterr().out.splitlines()[-1] == "7 passed, 0 failed"
