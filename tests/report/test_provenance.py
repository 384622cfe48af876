"""README markers round-trip, and the banner check notices every kind of staleness."""

from __future__ import annotations

from pathlib import Path

import pytest

from report import provenance as pv

TABLE = "| a | b |\n| --- | --- |\n| 1 | 2 |"


def _readme(block: str) -> str:
    return f"# title\n\nbefore\n\n{block}\n\nafter\n"


def test_markers_round_trip():
    block = pv.readme_block(TABLE)
    text = _readme(pv.readme_block("old"))
    new = pv.replace_block(text, block, "README.md")
    assert pv.extract_block(new, "README.md") == block
    assert new.startswith("# title\n\nbefore\n\n") and new.endswith("\n\nafter\n")
    assert pv.replace_block(new, block, "README.md") == new


@pytest.mark.parametrize("text, message", [
    ("no markers", "found 0 begin and 0 end"),
    (f"{pv.BEGIN}\n{pv.BEGIN}\n{pv.END}", "found 2 begin and 1 end"),
    (f"{pv.END}\nx\n{pv.BEGIN}", "end marker comes before"),
])
def test_bad_markers_are_named(text, message):
    with pytest.raises(pv.StaleError, match=message):
        pv.extract_block(text, "README.md")


@pytest.fixture()
def repo(tmp_path: Path) -> Path:
    """A miniature repository with one file of each hashed kind."""
    for rel in ("codegen/a.py", "hil/sim/b.py", "report/c.py", "report/rows.csv",
                "firmware/generated/t.h", "firmware/protocol/x.dbc", "requirements.txt",
                "vehicle.toml", "codegen/unrelated.txt"):
        (tmp_path / rel).parent.mkdir(parents=True, exist_ok=True)
        (tmp_path / rel).write_text(rel + "\n")
    return tmp_path


def _write_current(repo: Path) -> tuple[Path, Path]:
    digest = pv.inputs_sha256(repo / "vehicle.toml", repo)
    block = pv.readme_block(TABLE)
    results, readme = repo / "docs" / "results.md", repo / "README.md"
    results.parent.mkdir()
    results.write_text(pv.banner(digest) + "\n\n# results\n\n" + block + "\n")
    readme.write_text(_readme(block))
    return results, readme


def test_check_passes_when_current(repo):
    results, readme = _write_current(repo)
    assert pv.check(results, readme, repo / "vehicle.toml", repo) == pv.inputs_sha256(
        repo / "vehicle.toml", repo)


@pytest.mark.parametrize("changed", ["codegen/a.py", "hil/sim/b.py", "report/c.py",
                                     "report/rows.csv", "firmware/generated/t.h",
                                     "firmware/protocol/x.dbc", "requirements.txt",
                                     "vehicle.toml"])
def test_check_detects_a_changed_input(repo, changed):
    results, readme = _write_current(repo)
    (repo / changed).write_text("changed\n")
    with pytest.raises(pv.StaleError, match="made from other inputs"):
        pv.check(results, readme, repo / "vehicle.toml", repo)


def test_check_detects_a_new_input(repo):
    results, readme = _write_current(repo)
    (repo / "codegen" / "new.py").write_text("x = 1\n")
    with pytest.raises(pv.StaleError, match="made from other inputs"):
        pv.check(results, readme, repo / "vehicle.toml", repo)


def test_unhashed_files_do_not_matter(repo):
    results, readme = _write_current(repo)
    (repo / "codegen" / "unrelated.txt").write_text("changed\n")
    pv.check(results, readme, repo / "vehicle.toml", repo)


def test_check_detects_an_edited_readme_table(repo):
    results, readme = _write_current(repo)
    readme.write_text(readme.read_text().replace("| 1 | 2 |", "| 1 | 3 |"))
    with pytest.raises(pv.StaleError, match="README.md: the results table differs"):
        pv.check(results, readme, repo / "vehicle.toml", repo)


def test_check_detects_missing_or_unbannered_results(repo):
    results, readme = _write_current(repo)
    results.write_text("# hand-written\n")
    with pytest.raises(pv.StaleError, match="no `python -m report` banner"):
        pv.check(results, readme, repo / "vehicle.toml", repo)
    results.unlink()
    with pytest.raises(pv.StaleError, match="missing; run `make report`"):
        pv.check(results, readme, repo / "vehicle.toml", repo)
