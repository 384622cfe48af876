"""Tests of the Cortex-M4 cross-test and bench scripts (firmware/ports/cortex-m4/*.py): the output
comparison must catch any difference, the trace counter must attribute instructions exactly, and
QEMU command lines must refuse arguments the target cannot split."""

from __future__ import annotations

import sys
from pathlib import Path

import pytest

PORT = Path(__file__).resolve().parents[2] / "firmware" / "ports" / "cortex-m4"
sys.path.insert(0, str(PORT))

import bench_cross  # noqa: E402
import cross_test  # noqa: E402
import qemu_run  # noqa: E402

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
    counts = bench_cross.count_calls(trace, entries, sites)
    assert counts == {"f": [8, 8], "g": [2, 2]}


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
