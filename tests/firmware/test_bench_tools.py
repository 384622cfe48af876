"""Helpers of `make bench-firmware` and `make test-firmware`: callgrind parsing, bound reading."""

from __future__ import annotations

import json

import pytest

from bench import firmware as bench_report
from tests.firmware import float_bound

# Two call sites of ctrl_step (one from main, one from ecu_on_frame), compressed names reused.
PROFILE = """\
version: 1
creator: callgrind-3.19.0
events: Ir
fl=(1) fw_bench.c
fn=(1) main
0 10
cfl=(2) controller.c
cfn=(2) ctrl_step
calls=3 0
0 1200
cfn=(3) ecu_on_frame
calls=2 0
0 3000
fl=(3) ecu.c
fn=(3)
0 50
cfl=(2)
cfn=(2)
calls=2 0
+2 800
"""


def test_inclusive_costs_sum_every_call_site():
    costs = bench_report.inclusive_costs(PROFILE)
    assert costs["ctrl_step"] == (5, 2000)
    assert costs["ecu_on_frame"] == (2, 3000)
    assert "main" not in costs  # never called


def test_inclusive_costs_reject_other_profiles():
    with pytest.raises(ValueError, match="events: Ir"):
        bench_report.inclusive_costs("events: Dr\n")
    with pytest.raises(ValueError, match=r"\(7\)"):
        bench_report.inclusive_costs("events: Ir\ncfn=(7)\ncalls=1 0\n0 5\n")


def _node(title: str, size: int | None = None, kind: str = "static") -> str:
    label = f"{title}\\nfile.c:1:1" + (f"\\n{size} bytes ({kind})" if size is not None else "")
    return f'node: {{ title: "{title}" label: "{label}" }}\n'


def _edge(a: str, b: str) -> str:
    return f'edge: {{ sourcename: "{a}" targetname: "{b}" label: "x" }}\n'


GRAPH = [
    _node("a.c:ecu_on_frame", 32) + _node("a.c:run_period", 80) + _node("hal_can_send")
    + _edge("a.c:ecu_on_frame", "a.c:run_period") + _edge("a.c:ecu_on_frame", "small")
    + _edge("a.c:run_period", "hal_can_send") + _edge("a.c:run_period", "ctrl_step"),
    _node("b.c:ctrl_step", 240) + _node("b.c:small", 8),
]


def test_worst_stack_follows_the_deepest_chain():
    frames, edges = bench_report.call_graph(GRAPH)
    assert bench_report.worst_stack("ecu_on_frame", frames, edges) == (
        352, ["ecu_on_frame", "run_period", "ctrl_step"])
    assert bench_report.worst_stack("small", frames, edges) == (8, ["small"])


def test_worst_stack_refuses_unknown_dynamic_and_recursive():
    frames, edges = bench_report.call_graph(GRAPH + [_edge("b.c:small", "memcpy")])
    with pytest.raises(ValueError, match="memcpy"):
        bench_report.worst_stack("ecu_on_frame", frames, edges)
    # GCC gives the bound of a dynamic,bounded frame: it counts; an unbounded one is refused
    assert bench_report.call_graph([_node("c.c:f", 192, "dynamic,bounded")])[0] == {"f": 192}
    with pytest.raises(ValueError, match="f has a dynamic frame"):
        bench_report.call_graph([_node("c.c:f", 16, "dynamic")])
    frames, edges = bench_report.call_graph(GRAPH + [_edge("b.c:ctrl_step", "a.c:run_period")])
    with pytest.raises(ValueError, match="recursion"):
        bench_report.worst_stack("ecu_on_frame", frames, edges)


def test_report_needs_every_function(tmp_path):
    (tmp_path / "cg.out").write_text(PROFILE)
    (tmp_path / "meta.json").write_text(json.dumps({"nx": 2, "ny": 2}))
    (tmp_path / "golden.json").write_text(json.dumps(
        {"float_bound_N": 1.0, "runs": [], "max_float_error_N": 0.5}))
    graph = GRAPH[0] + GRAPH[1] + _node("a.c:ecu_on_tick", 16) + _node("a.c:ecu_on_idle", 16)
    (tmp_path / "core.ci").write_text(graph)
    args = ["--callgrind", str(tmp_path / "cg.out"), "--meta", str(tmp_path / "meta.json"),
            "--golden", str(tmp_path / "golden.json"), "--callgraph", str(tmp_path / "core.ci"),
            "--out", str(tmp_path / "fw.json")]
    assert bench_report.main(args) == 1  # ecu_on_tick missing
    assert not (tmp_path / "fw.json").exists()
    (tmp_path / "cg.out").write_text(PROFILE + "cfn=(4) ecu_on_tick\ncalls=4 0\n0 4000\n")
    assert bench_report.main(args) == 1  # sched_step missing
    (tmp_path / "cg.out").write_text(PROFILE + "cfn=(4) ecu_on_tick\ncalls=4 0\n0 4000\n"
                                     "cfn=(5) sched_step\ncalls=2 0\n0 2200\n")
    assert bench_report.main(args) == 0
    report = json.loads((tmp_path / "fw.json").read_text())
    assert report["host_instructions_per_call"] == {
        "ctrl_step": 400.0, "sched_step": 1100.0, "ecu_on_frame": 1500.0, "ecu_on_tick": 1000.0}
    assert report["golden_max_float_error_N"] == 0.5
    assert report["host_stack_bytes"]["ecu_on_frame"] == 352


def test_float_bound_reads_the_proven_total(tmp_path, capsys):
    path = tmp_path / "summary.json"
    path.write_text(json.dumps({"error_bound_N": {"total": 0.0123456789}}))
    assert float_bound.main([str(path)]) == 0
    assert capsys.readouterr().out.strip() == "0.0123457"


@pytest.mark.parametrize("doc", [{}, {"error_bound_N": {"total": -1}},
                                 {"error_bound_N": {"total": "nan"}}])
def test_float_bound_refuses_missing_or_bad_values(tmp_path, capsys, doc):
    path = tmp_path / "summary.json"
    path.write_text(json.dumps(doc))
    assert float_bound.main([str(path)]) == 1
    assert "summary.json" in capsys.readouterr().err


def test_float_bound_names_a_missing_file(tmp_path, capsys):
    assert float_bound.main([str(tmp_path / "nope.json")]) == 1
    assert "nope.json" in capsys.readouterr().err
