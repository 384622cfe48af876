"""The bit-exact model of the C step: rounding, saturation, hand-computed steps, proven bounds."""

from __future__ import annotations

import math
import random
from fractions import Fraction

import pytest

from codegen.implement.fixedpoint import (
    INT32_MAX,
    INT32_MIN,
    Bounds,
    FixedController,
    FixedTables,
    rshr,
    sat32,
)


def rshr_reference(a: int, s: int) -> int:
    """round(a / 2^s) with ties towards +inf, by exact rational arithmetic."""
    return math.floor(Fraction(a, 1 << s) + Fraction(1, 2)) if s else a


def test_rshr_ties_go_up_and_negatives_floor():
    assert [rshr(v, 1) for v in (-3, -2, -1, 0, 1, 2, 3)] == [-1, -1, 0, 0, 1, 1, 2]
    assert rshr(-5, 2) == -1 and rshr(-6, 2) == -1 and rshr(-7, 2) == -2
    assert rshr(12345, 0) == 12345


def test_rshr_matches_exact_rounding_on_random_int64():
    rng = random.Random(7)
    for _ in range(5000):
        a = rng.randrange(-(1 << 63), 1 << 63)
        s = rng.randrange(0, 63)
        assert rshr(a, s) == rshr_reference(a, s), (a, s)


def test_rshr_rejects_shift_out_of_range():
    with pytest.raises(ValueError, match="shift"):
        rshr(1, 63)


def test_sat32():
    assert sat32(1 << 40) == INT32_MAX and sat32(-(1 << 40)) == INT32_MIN and sat32(-5) == -5


def one_state_tables(bounds: Bounds | None = None) -> FixedTables:
    """x⁺ = (3/4) x + y0 + 2 y1 − u/2 (shift 2), u = rshr(x + 4 y0, 1), clamp 100."""
    return FixedTables(nx=1, ny=2, out_coef=(1, 4, 0), out_shift=1,
                       state_coef=((3, 4, 8, -2),), state_shift=(2,), force_limit_raw=100,
                       input_scale=(1e-5, 0.002), force_scale=0.1, bounds=bounds)


def test_step_hand_computed():
    fc = FixedController(one_state_tables())
    # k=0: x=0, acc=4*10=40 → u=rshr(40,1)=20; x⁺=rshr(0+40+2*(-3)*... )
    u0 = fc.step(10, -3)
    assert u0 == 20
    assert fc.x == [rshr(4 * 10 + 8 * (-3) - 2 * 20, 2)]  # = rshr(-24, 2) = -6
    assert fc.x == [-6]
    u1 = fc.step(-1, 0)  # acc = -6 - 4 = -10 → -5
    assert u1 == -5
    assert fc.x == [rshr(3 * -6 + 4 * -1 - 2 * -5, 2)]  # rshr(-12, 2) = -3


def test_step_clamps_and_uses_applied_force():
    fc = FixedController(one_state_tables())
    u = fc.step(1000, 0)  # u_unsat = 2000 → clamped to 100
    assert u == 100 and fc.u_unsat == 2000
    assert fc.x == [rshr(4 * 1000 - 2 * 100, 2)]


def test_step_asserts_proven_bounds():
    tight = Bounds(state=(5,), out_acc=1 << 40, state_acc=(1 << 40,))
    fc = FixedController(one_state_tables(tight))
    with pytest.raises(OverflowError, match=r"x\[0\]"):
        fc.step(10, -3)  # x becomes -6, above the (wrong) bound 5


def test_step_rejects_non_int16_inputs():
    fc = FixedController(one_state_tables())
    with pytest.raises(ValueError, match="acc_raw"):
        fc.step(0, 40000)


def test_tables_reject_bad_shapes_and_ranges():
    with pytest.raises(ValueError, match="out_coef"):
        FixedTables(1, 2, (1, 2), 1, ((1, 2, 3, 4),), (1,), 100, (1.0, 1.0), 0.1)
    with pytest.raises(ValueError, match="int32"):
        FixedTables(1, 2, (1 << 31, 0, 0), 1, ((1, 2, 3, 4),), (1,), 100, (1.0, 1.0), 0.1)
    with pytest.raises(ValueError, match="state_shift"):
        FixedTables(1, 2, (1, 0, 0), 1, ((1, 2, 3, 4),), (63,), 100, (1.0, 1.0), 0.1)


def test_json_round_trip():
    t = one_state_tables()
    back = FixedTables.from_json(t.to_json())
    assert back == t
    with pytest.raises(ValueError, match="out_shift"):
        FixedTables.from_json({k: v for k, v in t.to_json().items() if k != "out_shift"})


def test_paper_tables_run_adversarial_sequences_within_proof(paper_result):
    """Full-range sequences: every partial sum and state stays within the proven bound."""
    t = paper_result.quantized.tables
    assert t.bounds is not None
    for name in ("square_fullscale", "random_int16", "saturating"):
        comp = paper_result.comparisons[name]
        fc = FixedController(t)  # raises OverflowError on any bound violation
        forces = fc.run((int(d), int(a)) for d, a in comp.inputs)
        assert forces == comp.force_raw.tolist()
        assert max(abs(f) for f in forces) <= t.force_limit_raw
