"""codegen.files: whole-or-nothing writes shared by every stage."""

from __future__ import annotations

import math
from pathlib import Path

import pytest

from codegen.files import write_bytes_atomic, write_files_atomic, write_json, write_text_atomic


def test_single_files_are_replaced_whole_and_folders_created(tmp_path):
    path = write_text_atomic(tmp_path / "a" / "b.txt", "first\n")
    assert path.read_text() == "first\n"
    write_bytes_atomic(path, b"\x00second")
    assert path.read_bytes() == b"\x00second"
    assert sorted(p.name for p in path.parent.iterdir()) == ["b.txt"]   # no temporary left


def test_a_failed_write_of_several_files_changes_none(tmp_path, monkeypatch):
    first, second = tmp_path / "one.h", tmp_path / "two.c"
    write_files_atomic({first: "old 1", second: "old 2"})
    real = Path.write_bytes

    def full_disk(self, data):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(Path, "write_bytes", full_disk)
    with pytest.raises(OSError, match="No space"):
        write_files_atomic({first: "new 1", second: b"new 2"})     # text staged, bytes fail
    monkeypatch.setattr(Path, "write_bytes", real)
    assert (first.read_text(), second.read_text()) == ("old 1", "old 2")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["one.h", "two.c"]


def test_json_refuses_nan_when_asked_and_writes_nothing(tmp_path):
    path = write_json(tmp_path / "m.json", {"x": 1.5, "y": [1, 2]}, indent=2)
    assert path.read_text() == '{\n  "x": 1.5,\n  "y": [\n    1,\n    2\n  ]\n}\n'
    with pytest.raises(ValueError):
        write_json(tmp_path / "nan.json", {"x": math.nan}, allow_nan=False)
    assert not (tmp_path / "nan.json").exists()
