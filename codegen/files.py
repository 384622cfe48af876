"""Whole-or-nothing file output, shared by every stage that writes (codegen, the bench, benchmarks).

A reader never sees a half-written file: the content goes to a temporary file in the same folder,
which is then renamed over the target (``os.replace`` is atomic on one file system). For several
files (:func:`write_files_atomic`) every temporary is written before the first rename, so a
failure while writing (disk full, bad path) leaves all previous files untouched; the temporaries
are removed whatever happens.
"""

from __future__ import annotations

import json
import os
from collections.abc import Mapping
from pathlib import Path


def temporary_path(path: Path) -> Path:
    """Where ``path``'s content is staged: a hidden sibling, on the same file system."""
    return path.with_name(f".{path.name}.tmp")


def write_files_atomic(files: Mapping[str | Path, str | bytes], encoding: str = "utf-8") -> None:
    """Write every file of ``files`` (path → text or bytes) or, on a write error, none.

    Folders are created. All temporaries are written first, then renamed one by one.
    """
    staged: list[tuple[Path, Path]] = []
    try:
        for target, content in files.items():
            path = Path(target)
            path.parent.mkdir(parents=True, exist_ok=True)
            tmp = temporary_path(path)
            staged.append((tmp, path))
            if isinstance(content, bytes):
                tmp.write_bytes(content)
            else:
                tmp.write_text(content, encoding=encoding)
        for tmp, path in staged:
            os.replace(tmp, path)
    finally:
        for tmp, _ in staged:
            tmp.unlink(missing_ok=True)


def write_text_atomic(path: str | Path, text: str, encoding: str = "utf-8") -> Path:
    """Write ``text`` to ``path`` whole or not at all; create the folder; return the path."""
    write_files_atomic({path: text}, encoding)
    return Path(path)


def write_bytes_atomic(path: str | Path, data: bytes) -> Path:
    """Binary twin of :func:`write_text_atomic` (plots, traces)."""
    write_files_atomic({path: data})
    return Path(path)


def write_json(path: str | Path, doc: dict, indent: int = 1, allow_nan: bool = True) -> Path:
    """``doc`` as JSON (keys in insertion order, trailing newline), atomically.

    ``allow_nan=False`` refuses NaN and infinities (ValueError) instead of writing the
    non-standard ``NaN`` token.
    """
    return write_text_atomic(path, json.dumps(doc, indent=indent, allow_nan=allow_nan) + "\n")
