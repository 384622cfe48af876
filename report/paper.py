"""The paper's printed Tables 3 and 4 (``paper_rows.csv``), read and checked.

Both tables are RMS values: Table 3 on the class B road at 30 m/s, Table 4 over the Eq. 30 bump.
The paper prints body acceleration (m/s²), suspension deflection (m) and tyre deflection (m) for
C2 and C1 only. Its tyre deflection becomes a dynamic tyre load through its own tyre stiffness,
``F_t = k_u · (z_u − z_r)`` (Table 2: k_u = 185 000 N/m).
"""

from __future__ import annotations

import csv
import math
from dataclasses import dataclass
from pathlib import Path

ROWS_FILE = Path(__file__).with_name("paper_rows.csv")
TABLES = {3: "class B road, 30 m/s (RMS)", 4: "Eq. 30 bump (RMS)"}
QUANTITIES = {"body_acc": "m/s2", "susp_defl": "m", "tire_defl": "m"}
CONTROLLERS = ("c1", "c2")
PAPER_TIRE_STIFFNESS_N_PER_M = 185000.0  # Table 2, k_u


class PaperTableError(ValueError):
    """A malformed row of paper_rows.csv; the message names the line and column."""


@dataclass(frozen=True)
class PaperRow:
    """One printed value: table number, quantity, controller, value (in ``unit``)."""

    table: int
    quantity: str
    controller: str
    value: float
    unit: str


def read_rows(path: str | Path = ROWS_FILE) -> dict[tuple[int, str, str], float]:
    """{(table, quantity, controller): value} from ``path``; every table complete.

    Raises
    ------
    PaperTableError
        Wrong column count, unknown table/quantity/controller, bad unit, non-positive or
        non-numeric value, a duplicate or a missing entry (the line and column are named).
    """
    path = Path(path)
    out: dict[tuple[int, str, str], float] = {}
    with path.open(encoding="utf-8", newline="") as fh:
        for line_no, cells in enumerate(csv.reader(fh), start=1):
            if not cells or cells[0].lstrip().startswith("#"):
                continue
            where = f"{path.name}:{line_no}"
            if len(cells) != 5:
                raise PaperTableError(f"{where}: need 5 columns (table,quantity,controller,"
                                      f"value,unit), got {len(cells)}")
            table, quantity, controller, value, unit = (c.strip() for c in cells)
            if not table.isdigit() or int(table) not in TABLES:
                raise PaperTableError(f"{where}: table: must be one of {sorted(TABLES)}, "
                                      f"got {table!r}")
            if quantity not in QUANTITIES:
                raise PaperTableError(f"{where}: quantity: must be one of "
                                      f"{', '.join(QUANTITIES)}, got {quantity!r}")
            if controller not in CONTROLLERS:
                raise PaperTableError(f"{where}: controller: must be c1 or c2, got "
                                      f"{controller!r}")
            if unit != QUANTITIES[quantity]:
                raise PaperTableError(f"{where}: unit: {quantity} is in "
                                      f"{QUANTITIES[quantity]}, got {unit!r}")
            try:
                number = float(value)
            except ValueError:
                raise PaperTableError(f"{where}: value: not a number: {value!r}") from None
            if not (math.isfinite(number) and number > 0):
                raise PaperTableError(f"{where}: value: must be a positive number, got {value!r}")
            key = (int(table), quantity, controller)
            if key in out:
                raise PaperTableError(f"{where}: duplicate entry for table {table}, "
                                      f"{quantity}, {controller}")
            out[key] = number
    missing = [k for k in ((t, q, c) for t in TABLES for q in QUANTITIES for c in CONTROLLERS)
               if k not in out]
    if missing:
        raise PaperTableError(f"{path.name}: missing entries: {missing}")
    return out


def paper_tire_load(rows: dict[tuple[int, str, str], float], table: int, controller: str) -> float:
    """The dynamic tyre load (N) the paper's printed tyre deflection implies, k_u · deflection."""
    return PAPER_TIRE_STIFFNESS_N_PER_M * rows[(table, "tire_defl", controller)]
