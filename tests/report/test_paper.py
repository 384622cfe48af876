"""The paper's printed rows (report/paper_rows.csv) parse, and bad rows are refused by line."""

from __future__ import annotations

import pytest

from report import paper


def test_rows_parse_complete():
    rows = paper.read_rows()
    assert len(rows) == len(paper.TABLES) * len(paper.QUANTITIES) * len(paper.CONTROLLERS)
    # Table 3 as printed: C1 3.1 m/s², 0.15 m, 0.08 m
    assert rows[(3, "body_acc", "c1")] == 3.1
    assert rows[(3, "susp_defl", "c1")] == 0.15
    assert paper.paper_tire_load(rows, 3, "c1") == pytest.approx(185000.0 * 0.08)
    # the paper's improvement rows: C1 below C2 on every line of both tables
    for t in paper.TABLES:
        for q in paper.QUANTITIES:
            assert rows[(t, q, "c1")] < rows[(t, q, "c2")]


GOOD = "3,body_acc,c1,3.1,m/s2\n"


@pytest.mark.parametrize("line, message", [
    ("3,body_acc,c1,3.1\n", "need 5 columns"),
    ("5,body_acc,c1,3.1,m/s2\n", "table: must be one of"),
    ("3,speed,c1,3.1,m/s2\n", "quantity: must be one of"),
    ("3,body_acc,c9,3.1,m/s2\n", "controller: must be c1 or c2"),
    ("3,body_acc,c1,3.1,m\n", "unit: body_acc is in m/s2"),
    ("3,body_acc,c1,abc,m/s2\n", "value: not a number"),
    ("3,body_acc,c1,-1,m/s2\n", "value: must be a positive number"),
    (GOOD, "duplicate entry"),
])
def test_bad_rows_name_line_and_column(tmp_path, line, message):
    text = paper.ROWS_FILE.read_text(encoding="utf-8") + line
    path = tmp_path / "rows.csv"
    path.write_text(text, encoding="utf-8")
    n = len(text.splitlines())
    with pytest.raises(paper.PaperTableError, match=message) as info:
        paper.read_rows(path)
    assert f"rows.csv:{n}" in str(info.value)


def test_missing_entry_is_named(tmp_path):
    lines = [x for x in paper.ROWS_FILE.read_text(encoding="utf-8").splitlines()
             if not x.startswith("4,tire_defl,c1")]
    path = tmp_path / "rows.csv"
    path.write_text("\n".join(lines) + "\n", encoding="utf-8")
    with pytest.raises(paper.PaperTableError, match=r"missing entries: \[\(4, 'tire_defl', 'c1'\)"):
        paper.read_rows(path)
