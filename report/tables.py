"""Markdown building blocks: number formats, tables and a generic view of a JSON summary."""

from __future__ import annotations

import math

MAX_ROWS = 40
MAX_COLUMNS = 9


def num(x: float | None, digits: int = 3) -> str:
    """``x`` with ``digits`` significant digits ("–" for None or non-finite)."""
    if x is None or not isinstance(x, int | float) or not math.isfinite(x):
        return "–"
    if x == 0:
        return "0"
    return f"{x:.{digits}g}" if abs(x) < 1e-3 or abs(x) >= 1e5 else \
        f"{x:.{max(digits - 1 - int(math.floor(math.log10(abs(x)))), 0)}f}"


def pct(x: float, base: float) -> str:
    """Change of ``x`` against ``base`` in per cent, signed."""
    return f"{100 * (x / base - 1):+.0f} %" if base else "–"


def table(header: list[str], rows: list[list[str]]) -> str:
    """A GitHub-flavoured markdown table."""
    lines = ["| " + " | ".join(header) + " |", "| " + " | ".join("---" for _ in header) + " |"]
    lines += ["| " + " | ".join(r) + " |" for r in rows]
    return "\n".join(lines)


def _scalar(v) -> bool:
    return isinstance(v, str | bool | int | float) or v is None


def _cell(v) -> str:
    if isinstance(v, bool) or v is None or isinstance(v, str):
        return str(v)
    return num(float(v), 4)


def json_view(doc: dict) -> str:
    """A readable view of a results summary whose layout this module does not know: its scalar
    fields as a list, and each list of objects (or object of objects) as a table of their scalar
    fields (first :data:`MAX_COLUMNS` columns, first :data:`MAX_ROWS` rows)."""
    parts, scalars = [], []
    for key, value in doc.items():
        if _scalar(value):
            scalars.append(f"- `{key}`: {_cell(value)}")
            continue
        items = (list(value.items()) if isinstance(value, dict)
                 else list(enumerate(value)) if isinstance(value, list) else [])
        rows = [(k, v) for k, v in items if isinstance(v, dict)]
        if not rows:
            if isinstance(value, dict):
                flat = [f"`{k}` {_cell(v)}" for k, v in value.items() if _scalar(v)]
                if flat:
                    scalars.append(f"- `{key}`: " + ", ".join(flat))
            continue
        columns: list[str] = []
        for _, v in rows:
            columns += [c for c, x in v.items() if _scalar(x) and c not in columns]
        columns = columns[:MAX_COLUMNS]
        body = [[str(k)] + [_cell(v.get(c)) if c in v else "" for c in columns]
                for k, v in rows[:MAX_ROWS]]
        more = f"\n\n({len(rows) - MAX_ROWS} more rows in the file)" if len(rows) > MAX_ROWS else ""
        parts.append(f"`{key}`:\n\n" + table([""] + columns, body) + more)
    return "\n\n".join((["\n".join(scalars)] if scalars else []) + parts)
