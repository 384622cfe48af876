"""The one bit-exact Python model of the firmware's fixed-point controller step.

The arithmetic is the contract of docs/architecture.md ("Fixed-point controller step"), on exact
Python integers::

    acc     = Σ_j out_coef[j] · v[j],            v = [x_0..x_{nx−1}, y_0..y_{ny−1}]    (int64)
    u_unsat = sat32(rshr(acc, out_shift))
    u       = min(max(u_unsat, −force_limit_raw), +force_limit_raw)
    acc_i   = Σ_j state_coef[i][j] · w[j],       w = [x, y, u]                       (int64)
    x_i    ← sat32(rshr(acc_i, state_shift[i]))  (every row from the old x)

with ``rshr(a, s) = floor((a + 2^(s−1)) / 2^s)`` (round to nearest, ties towards +∞) for s ≥ 1.
Every intermediate is checked against the bound :mod:`codegen.implement.quantize` proved for it
(or, for
tables read back from design.json without their proof, against the int32 / int64 ranges), so a
test or bench run that would overflow in C fails loudly here instead.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field

INT16_MIN, INT16_MAX = -(1 << 15), (1 << 15) - 1
INT32_MIN, INT32_MAX = -(1 << 31), (1 << 31) - 1
INT64_MIN, INT64_MAX = -(1 << 63), (1 << 63) - 1
MAX_SHIFT = 62


def rshr(value: int, shift: int) -> int:
    """Rounding arithmetic right shift: ``floor((value + 2^(shift−1)) / 2^shift)``, ``value`` if 0.

    Python's ``>>`` on negative integers is the mathematical floor, which is what the contract
    asks for (C's ``>>`` on a negative is implementation-defined, so the firmware does not use it).
    """
    if not 0 <= shift <= MAX_SHIFT:
        raise ValueError(f"shift: must be in 0..{MAX_SHIFT}, got {shift}")
    if shift == 0:
        return value
    return (value + (1 << (shift - 1))) >> shift


def sat32(value: int) -> int:
    """Saturate to [INT32_MIN, INT32_MAX]."""
    return min(max(value, INT32_MIN), INT32_MAX)


@dataclass(frozen=True)
class Bounds:
    """Proven magnitude bounds (raw integers) for every quantity of one step.

    ``state[i]`` bounds |x_i|, ``out_acc`` bounds every partial sum of the output accumulator and
    ``state_acc[i]`` every partial sum of row i (including the rounding constant 2^(s−1)).
    """

    state: tuple[int, ...]
    out_acc: int
    state_acc: tuple[int, ...]


@dataclass(frozen=True)
class FixedTables:
    """The generated C tables (``ctrl_tables_t``) plus their scaling and, if known, their proof.

    ``input_scale[j]`` is the SI value of one raw count of input j, ``force_scale`` that of one
    raw force count, ``state_scale[i]`` that of one count of state i (SI of the realisation the
    quantiser used; informative, the C never sees it).
    """

    nx: int
    ny: int
    out_coef: tuple[int, ...]
    out_shift: int
    state_coef: tuple[tuple[int, ...], ...]
    state_shift: tuple[int, ...]
    force_limit_raw: int
    input_scale: tuple[float, ...]
    force_scale: float
    state_scale: tuple[float, ...] = field(default=(), compare=False)
    bounds: Bounds | None = field(default=None, compare=False)

    def __post_init__(self) -> None:
        nx, ny = self.nx, self.ny
        if len(self.out_coef) != nx + ny:
            raise ValueError(f"out_coef: must have nx + ny = {nx + ny} entries")
        if len(self.state_coef) != nx or any(len(r) != nx + ny + 1 for r in self.state_coef):
            raise ValueError(f"state_coef: must be {nx} rows of nx + ny + 1 = {nx + ny + 1}")
        if len(self.state_shift) != nx or len(self.input_scale) != ny:
            raise ValueError("state_shift / input_scale: wrong length")
        coefs = list(self.out_coef) + [c for row in self.state_coef for c in row]
        if any(not INT32_MIN <= c <= INT32_MAX for c in coefs):
            raise ValueError("out_coef/state_coef: every coefficient must fit int32")
        for name, s in [("out_shift", self.out_shift)] + [
            (f"state_shift[{i}]", s) for i, s in enumerate(self.state_shift)
        ]:
            if not 0 <= s <= MAX_SHIFT:
                raise ValueError(f"{name}: must be in 0..{MAX_SHIFT}, got {s}")
        if not 0 <= self.force_limit_raw <= INT32_MAX:
            raise ValueError(f"force_limit_raw: must be in 0..INT32_MAX, got "
                             f"{self.force_limit_raw}")

    def to_json(self) -> dict:
        """The ``"fixed"`` object of design.json: exactly the C tables and the raw scales."""
        return {
            "nx": self.nx,
            "out_coef": list(self.out_coef),
            "out_shift": self.out_shift,
            "state_coef": [list(r) for r in self.state_coef],
            "state_shift": list(self.state_shift),
            "force_limit_raw": self.force_limit_raw,
            "input_scale": list(self.input_scale),
            "force_scale": self.force_scale,
        }

    @classmethod
    def from_json(cls, doc: dict) -> FixedTables:
        """Tables from design.json's ``"fixed"`` object (no proof attached: range checks only)."""
        try:
            return cls(
                nx=int(doc["nx"]),
                ny=len(doc["input_scale"]),
                out_coef=tuple(int(c) for c in doc["out_coef"]),
                out_shift=int(doc["out_shift"]),
                state_coef=tuple(tuple(int(c) for c in r) for r in doc["state_coef"]),
                state_shift=tuple(int(s) for s in doc["state_shift"]),
                force_limit_raw=int(doc["force_limit_raw"]),
                input_scale=tuple(float(s) for s in doc["input_scale"]),
                force_scale=float(doc["force_scale"]),
            )
        except KeyError as exc:
            raise ValueError(f"design.json fixed: missing key {exc.args[0]!r}") from None


class FixedController:
    """Step the tables exactly as the C does; ``x`` (list of int) is the state, readable."""

    def __init__(self, tables: FixedTables) -> None:
        if tables.ny != 2:
            raise ValueError(f"tables: ny must be 2 for step(defl, acc), got {tables.ny}")
        self.tables = tables
        nx = tables.nx
        if tables.bounds is not None:
            self._state_bound = tables.bounds.state
            self._out_acc_bound = tables.bounds.out_acc
            self._state_acc_bound = tables.bounds.state_acc
        else:
            self._state_bound = (INT32_MAX,) * nx
            self._out_acc_bound = INT64_MAX
            self._state_acc_bound = (INT64_MAX,) * nx
        self.x: list[int] = [0] * nx
        self.u_unsat = 0

    def reset(self) -> None:
        """x ← 0 (the firmware's start state)."""
        self.x = [0] * self.tables.nx
        self.u_unsat = 0

    @staticmethod
    def _dot(coefs: Sequence[int], values: Sequence[int], bound: int, what: str) -> int:
        """Σ coefs·values, checking every partial sum against ``bound`` (the int64 proof)."""
        acc = 0
        for c, v in zip(coefs, values, strict=True):
            acc += c * v
            if abs(acc) > bound:
                raise OverflowError(f"{what}: partial sum {acc} exceeds the proven bound {bound}")
        return acc

    @staticmethod
    def _check_rounding(acc: int, shift: int, bound: int, what: str) -> None:
        """``acc + 2^(shift−1)`` within ``bound``: the C forms it in int64 (rshr's precondition)."""
        half = (1 << (shift - 1)) if shift else 0
        if abs(acc + half) > bound:
            raise OverflowError(f"{what}: rounding sum {acc + half} exceeds the proven bound "
                                f"{bound}")

    @staticmethod
    def _inputs(defl_raw: int, acc_raw: int) -> tuple[int, int]:
        y = (int(defl_raw), int(acc_raw))
        for name, value in zip(("defl_raw", "acc_raw"), y, strict=True):
            if not INT16_MIN <= value <= INT16_MAX:
                raise ValueError(f"{name}: must be an int16 count, got {value}")
        return y

    def output(self, defl_raw: int, acc_raw: int) -> int:
        """The clamped raw force of this period from x_k (the state is not advanced)."""
        t = self.tables
        v = (*self.x, *self._inputs(defl_raw, acc_raw))
        acc = self._dot(t.out_coef, v, self._out_acc_bound, "out_acc")
        self._check_rounding(acc, t.out_shift, self._out_acc_bound, "out_acc")
        self.u_unsat = sat32(rshr(acc, t.out_shift))
        return min(max(self.u_unsat, -t.force_limit_raw), t.force_limit_raw)

    def update(self, defl_raw: int, acc_raw: int, u: int) -> None:
        """x_k → x_{k+1} with the applied force ``u`` (|u| ≤ force_limit_raw, which the proof
        assumes: a crossfade of two clamped forces is one)."""
        t = self.tables
        if not abs(u) <= t.force_limit_raw:
            raise ValueError(f"u: must be within +-force_limit_raw = {t.force_limit_raw}, "
                             f"got {u}")
        w = (*self.x, *self._inputs(defl_raw, acc_raw), int(u))
        new_x = []
        for i, (row, shift) in enumerate(zip(t.state_coef, t.state_shift, strict=True)):
            acc_i = self._dot(row, w, self._state_acc_bound[i], f"state_acc[{i}]")
            self._check_rounding(acc_i, shift, self._state_acc_bound[i], f"state_acc[{i}]")
            xi = rshr(acc_i, shift)
            if abs(xi) > self._state_bound[i]:
                raise OverflowError(f"x[{i}] = {xi} exceeds the proven bound "
                                    f"{self._state_bound[i]}")
            new_x.append(sat32(xi))
        self.x = new_x

    def step(self, defl_raw: int, acc_raw: int) -> int:
        """One control period: raw sensor counts in, raw force count out (:meth:`output`, then
        :meth:`update` with that force)."""
        u = self.output(defl_raw, acc_raw)
        self.update(defl_raw, acc_raw, u)
        return u

    def run(self, inputs: Iterable[tuple[int, int]]) -> list[int]:
        """Reset, then step through (defl_raw, acc_raw) pairs; the raw forces."""
        self.reset()
        return [self.step(d, a) for d, a in inputs]
