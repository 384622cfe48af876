"""Whole-or-nothing file output, shared by every stage that writes (codegen, bench, benchmarks).

A reader never sees a half-written file: the text goes to a temporary file in the same folder,
which is then renamed over the target (``os.replace`` is atomic on one file system).
"""

from __future__ import annotations

import json
import os
from pathlib import Path


def write_text_atomic(path: str | Path, text: str, encoding: str = "utf-8") -> Path:
    """Write ``text`` to ``path`` whole or not at all; create the folder; return the path."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.tmp")
    try:
        tmp.write_text(text, encoding=encoding)
        os.replace(tmp, path)
    finally:
        tmp.unlink(missing_ok=True)
    return path


def write_bytes_atomic(path: str | Path, data: bytes) -> Path:
    """Binary twin of :func:`write_text_atomic` (plots)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.tmp")
    try:
        tmp.write_bytes(data)
        os.replace(tmp, path)
    finally:
        tmp.unlink(missing_ok=True)
    return path


def write_json(path: str | Path, doc: dict, indent: int = 1) -> Path:
    """``doc`` as JSON (keys in insertion order, trailing newline), atomically."""
    return write_text_atomic(path, json.dumps(doc, indent=indent) + "\n")
