"""Markdown building blocks: number formats, tables and a generic view of a JSON summary."""

from __future__ import annotations

import math

from hil.sim.robust import format_scheduled

MAX_ROWS = 40
MAX_COLUMNS = 10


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
    if not base:
        return "–"
    change = round(100 * (x / base - 1))
    return f"{change:+d} %" if change else "±0 %"


def table(header: list[str], rows: list[list[str]]) -> str:
    """A GitHub-flavoured markdown table."""
    lines = ["| " + " | ".join(header) + " |", "| " + " | ".join("---" for _ in header) + " |"]
    lines += ["| " + " | ".join(r) + " |" for r in rows]
    return "\n".join(lines)


def _scalar(v) -> bool:
    return isinstance(v, str | bool | int | float) or v is None


def _cell(v) -> str:
    if isinstance(v, bool | int | str) or v is None:
        return str(v)
    return num(float(v), 4)


def _flat(row: dict) -> dict:
    """Scalar fields of ``row``, with nested objects' scalars one level down as ``key.sub``."""
    out = {}
    for k, v in row.items():
        if _scalar(v):
            out[k] = v
        elif isinstance(v, dict):
            out |= {f"{k}.{s}": x for s, x in v.items() if _scalar(x)}
    return out


def rows_table(rows: list[tuple[str, dict]], first: str = "") -> str:
    """Objects as table rows: their scalar fields (nested one level, ``key.sub``) as columns,
    the first :data:`MAX_COLUMNS` columns and :data:`MAX_ROWS` rows."""
    flat = [(k, _flat(v)) for k, v in rows]
    columns: list[str] = []
    for _, v in flat:
        columns += [c for c in v if c not in columns]
    columns = columns[:MAX_COLUMNS]
    body = [[str(k)] + [_cell(v[c]) if c in v else "" for c in columns] for k, v in flat[:MAX_ROWS]]
    more = f"\n\n({len(rows) - MAX_ROWS} more rows in the file)" if len(rows) > MAX_ROWS else ""
    return table([first] + columns, body) + more


def json_view(doc: dict) -> str:
    """A readable view of a results summary whose layout this module does not know: its scalar
    fields as a list, and each list of objects (or object of objects) as a table
    (:func:`rows_table`)."""
    parts, scalars = [], []
    for key, value in doc.items():
        if _scalar(value):
            scalars.append(f"- `{key}`: {_cell(value)}")
            continue
        items = (list(value.items()) if isinstance(value, dict)
                 else list(enumerate(value)) if isinstance(value, list) else [])
        rows = [(str(k), v) for k, v in items if isinstance(v, dict)]
        if rows:
            parts.append(f"`{key}`:\n\n" + rows_table(rows))
        elif isinstance(value, dict):
            flat = [f"`{k}` {_cell(v)}" for k, v in value.items() if _scalar(v)]
            if flat:
                scalars.append(f"- `{key}`: " + ", ".join(flat))
        elif isinstance(value, list) and value and all(_scalar(v) for v in value):
            scalars.append(f"- `{key}`: " + ", ".join(_cell(v) for v in value))
    return "\n\n".join((["\n".join(scalars)] if scalars else []) + parts)


def robustness_view(doc: dict, per_car: bool = True) -> str:
    """build/codegen/robustness.json: per design whether it meets every requirement on every car
    of the box and its worst car for each figure, then (``per_car``) the firmware design (C1)
    car by car. A layout this does not know falls back to :func:`json_view`."""
    try:
        designs = doc["designs"]
        figures = list(next(iter(designs.values()))["worst"])
        rows = []
        for name, d in designs.items():
            cells = [name, "yes" if d["meets_every_requirement"] else "no"]
            for f in figures:
                w = d["worst"].get(f)
                cells.append("–" if not w else f"{_cell(w['value'])} ({w['car']})")
            cells.append(str(d.get("first_failure") or ""))
            rows.append(cells)
        out = table(["design", "meets all"] + [f"worst {f}" for f in figures]
                    + ["first failure"], rows)
        cars = designs.get("c1", {}).get("cars", []) if per_car else []
        if cars:
            out += "\n\nC1, car by car:\n\n" + rows_table(
                [(str(c.get("car", i)), {k: v for k, v in c.items() if k != "car"})
                 for i, c in enumerate(cars)], "car")
        extra = {k: v for k, v in doc.items() if k != "designs"}
        return json_view(extra) + "\n\n" + out
    except (KeyError, TypeError, AttributeError, StopIteration):
        return json_view(doc)


def robust_bench_view(doc: dict) -> str:
    """build/hil/robust/summary.json (``python -m hil robust``): the verdict per controller, RMS
    body acceleration per car and controller on the random road (its ratio to passive on that
    car and the worst limit ratio over every scenario; ``!`` an unstable loop), then the firmware
    runs over CAN against the float design. A layout this does not know: :func:`json_view`."""
    try:
        names = list(doc["controllers"])
        road = next((s for s in doc["scenarios"] if not s.startswith(("bump", "speed-bump"))),
                    doc["scenarios"][0])
        verdicts = [[n, "yes" if v["robust"] else "no", f"{len(v['unstable'])}",
                     f"{len(v['diverged_runs'])}", f"{len(v['limits_broken'])}",
                     num(v["worst_rms_ratio_to_passive"])]
                    for n, v in doc["verdict"].items()]
        total = len(doc["cars"])
        out = [f"{total} cars, `{'`, `'.join(doc['scenarios'])}` ({_cell(doc['duration_s'])} s "
               f"on the random road), plant {doc['plant']}, actuator "
               f"{_cell(doc['actuator']['bandwidth_hz'])} Hz with "
               f"{doc['actuator']['delay_samples']} samples of delay, seed {doc['seed']}.",
               table(["controller", "robust", f"unstable (of {total})", "diverged runs",
                      "limits broken", "worst RMS acc. / passive (random road)"], verdicts)]
        rows = []
        for car in doc["cars"]:
            cells = [car["name"]]
            for n in names:
                entry = car["controllers"][n]
                run = entry["scenarios"][road]
                worst = max((max(r["limit_ratios"].values()) for r in entry["scenarios"].values()
                             if r["finite"]), default=None)
                ratio = run.get("ratio_to_passive")
                acc = (num(run["rms_body_acc"]) if run["finite"] else "diverged")
                cells.append(acc + (f" ({ratio:.2f})" if ratio is not None else "")
                             + f" [{_cell(worst)}]" + ("" if entry["stable"] else " !"))
            rows.append(cells)
        out.append(f"RMS body acc. on `{road}` (m/s²), (its ratio to passive on that car), "
                   "[the worst limit ratio over every scenario: 3·RMS or peak over the limit], "
                   "! unstable loop:\n\n" + table(["car", *names], rows))
        bus = doc["bus"]
        runs = [[b["name"], num(b["spectral_radius"], 6), num(b["rms_body_acc"], 4),
                 num(b["float_rms_body_acc"], 4),
                 "–" if b["rel_err"] is None else f"{100 * b['rel_err']:.4f} %",
                 "yes" if b["within_1pct"] else "no"] for b in bus["runs"]]
        if runs:
            out.append(f"Firmware over CAN (`{bus['scenario']}`, {_cell(bus['duration_s'])} s "
                       f"each, cars: {bus['choice']}), against the float design on the same car "
                       "and road:\n\n" + table(["car", "ρ", "RMS acc. firmware (m/s²)", "float",
                                                "rel. error", "within 1 %"], runs))
        else:
            out.append(f"No firmware runs over CAN (cars: {bus['choice']}).")
        if bus.get("scheduled"):
            line = format_scheduled(bus["scheduled"])
            out.append(line[0].upper() + line[1:] + ".")
        return "\n\n".join(out)
    except (KeyError, TypeError, AttributeError, StopIteration, IndexError, ValueError):
        return json_view(doc)
