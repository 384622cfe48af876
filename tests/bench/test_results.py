"""``python -m bench merge``: build/bench/results.json as the union of the part files."""

from __future__ import annotations

import json

import pytest

from bench.__main__ import main
from bench.results import BenchResultError, merge


def parts(tmp_path, **docs) -> None:
    for name, doc in docs.items():
        (tmp_path / f"{name}.json").write_text(json.dumps(doc))


def test_merge_is_the_union_keyed_by_part(tmp_path):
    parts(tmp_path, hil={"steps_per_s": 415.0}, design={"wall_s": 9.1, "goal_met": True})
    (tmp_path / "results.json").write_text('{"old": {}}')     # the previous merge is not a part
    (tmp_path / "notes.txt").write_text("not a part")
    path, merged = merge(tmp_path, require=("design", "hil"))
    assert path == tmp_path / "results.json"
    assert list(merged) == ["design", "hil"]
    assert json.loads(path.read_text()) == {"design": {"wall_s": 9.1, "goal_met": True},
                                            "hil": {"steps_per_s": 415.0}}


@pytest.mark.parametrize(("text", "message"), [
    ("[1, 2]", r"bad.json: must hold a JSON object, holds list"),
    ("{broken", r"bad.json: cannot read the part's figures"),
])
def test_a_bad_part_is_named_and_nothing_is_written(tmp_path, text, message):
    parts(tmp_path, design={"wall_s": 1.0})
    (tmp_path / "results.json").write_text("{}\n")
    (tmp_path / "bad.json").write_text(text)
    with pytest.raises(BenchResultError, match=message):
        merge(tmp_path)
    assert (tmp_path / "results.json").read_text() == "{}\n"


def test_a_required_part_that_did_not_run_is_an_error(tmp_path, capsys):
    parts(tmp_path, design={"wall_s": 1.0})
    assert main(["merge", "--dir", str(tmp_path), "--require", "design", "cortex-m4"]) == 2
    assert "no figures of part(s) cortex-m4 (expected cortex-m4.json)" in capsys.readouterr().err
    assert not (tmp_path / "results.json").exists()
    assert main(["merge", "--dir", str(tmp_path / "empty")]) == 2
    assert "no part figures" in capsys.readouterr().err


def test_cli_writes_and_names_the_parts(tmp_path, capsys):
    parts(tmp_path, codegen={"regen_s": 8.0}, firmware={"ctrl_step": 280})
    assert main(["merge", "--dir", str(tmp_path), "--quiet"]) == 0
    assert capsys.readouterr().out == f"{tmp_path / 'results.json'}: 2 parts (codegen, firmware)\n"


def test_wall_times_join_the_results_marked_stale_from_another_commit(tmp_path):
    parts(tmp_path, design={"wall_s": 1.0})
    times = tmp_path / "times"
    times.mkdir()
    for name, seconds, commit, code in (("demo", 150.0, "abc", 0), ("test", 500.0, "abc", 0),
                                        ("lint", 3.5, "old", 0), ("test-hil", 250.0, "abc", 2)):
        (times / f"{name}.json").write_text(json.dumps(
            {"target": name, "seconds": seconds, "exit_code": code, "commit": commit,
             "dirty": False}))
    _, merged = merge(tmp_path, commit="abc")
    wall = merged["wall-times"]
    assert list(merged) == ["design", "wall-times"] and wall["commit"] == "abc"
    assert wall["targets"]["lint"]["stale"] and not wall["targets"]["demo"]["stale"]
    assert wall["targets"]["test-hil"]["exit_code"] == 2
    assert wall["goals"]["demo"] == {"goal_s": 180.0, "seconds": 150.0, "goal_met": True,
                                     "stale": False}
    assert wall["goals"]["test"]["goal_met"] is False              # 500 s > 8 min
    _, merged = merge(tmp_path, commit="new")
    assert all(t["stale"] for t in merged["wall-times"]["targets"].values())


def test_a_bad_wall_time_is_named(tmp_path):
    parts(tmp_path, design={"wall_s": 1.0})
    (tmp_path / "times").mkdir()
    (tmp_path / "times" / "lint.json").write_text('{"seconds": "fast"}')
    with pytest.raises(BenchResultError, match=r"lint.json: seconds: must be a number >= 0"):
        merge(tmp_path, commit="abc")
    assert not (tmp_path / "results.json").exists()


def test_timed_records_the_command_and_passes_its_exit_code(tmp_path):
    import sys

    from bench.timed import git_state
    from bench.timed import main as timed

    assert timed(["--name", "ok", "--dir", str(tmp_path), "--", sys.executable, "-c",
                  "import time; time.sleep(0.2)"]) == 0
    doc = json.loads((tmp_path / "ok.json").read_text())
    assert doc["target"] == "ok" and doc["exit_code"] == 0 and 0.2 <= doc["seconds"] < 30
    assert doc["commit"] == git_state()[0]
    assert timed(["--name", "bad", "--dir", str(tmp_path), "--", sys.executable, "-c",
                  "raise SystemExit(3)"]) == 3
    assert json.loads((tmp_path / "bad.json").read_text())["exit_code"] == 3
    assert timed(["--name", "x", "--dir", str(tmp_path), sys.executable]) == 2
    assert not (tmp_path / "x.json").exists()


def test_timed_records_nothing_under_make_dry_run(tmp_path, monkeypatch):
    import sys

    from bench.timed import dry_run
    from bench.timed import main as timed

    assert dry_run("n --no-print-directory") and dry_run("kn -j2")
    assert not dry_run("") and not dry_run("--no-print-directory") and not dry_run("k -j2")
    monkeypatch.setenv("MAKEFLAGS", "n")
    assert timed(["--name", "dry", "--dir", str(tmp_path), "--", sys.executable, "-c", ""]) == 0
    assert not (tmp_path / "dry.json").exists()
