"""Quantiser: ℓ1 bounds against brute force, row shifts, the proof on the paper tables."""

from __future__ import annotations

import math

import numpy as np
import pytest

from codegen.analysis import discretize as dz
from codegen.implement import realization
from codegen.implement.fixedpoint import INT32_MAX, INT64_MAX
from codegen.implement.quantize import (
    QuantizationError,
    l1_rows,
    quantize,
    quantize_row,
    raw_matrices,
    tables_to_controller,
)


def brute_l1(a, m, w, c=None, steps=200_000):
    c = np.eye(a.shape[0]) if c is None else c
    total, y = np.zeros(c.shape[0]), m.copy()
    for _ in range(steps):
        total += np.abs(c @ y) @ w
        y = a @ y
    return total


def test_l1_scalar_geometric_series():
    b = l1_rows(np.array([[0.9]]), np.array([[2.0]]), np.array([3.0]))
    assert b.rows[0] >= 60.0
    assert b.rows[0] == pytest.approx(60.0, rel=1e-6)


def test_l1_is_an_upper_bound_and_tight_for_a_non_normal_oscillator():
    a = np.array([[0.99, 0.5], [-0.02, 0.98]])
    m = np.array([[1.0, 0.0], [0.3, 1.0]])
    w = np.array([2.0, 5.0])
    c = np.array([[1.0, -2.0]])
    for cc in (None, c):
        ref = brute_l1(a, m, w, cc, steps=20_000)
        got = l1_rows(a, m, w, cc).rows
        assert np.all(got >= ref)
        np.testing.assert_allclose(got, ref, rtol=1e-6)


def test_l1_refuses_unstable():
    with pytest.raises(QuantizationError, match="Schur"):
        l1_rows(np.array([[1.0]]), np.array([[1.0]]), np.array([1.0]))


def test_quantize_row_takes_the_largest_safe_shift():
    coefs, s, bound = quantize_row(np.array([0.75, -0.001]), [1 << 31, 1 << 15], "row")
    assert max(abs(c) for c in coefs) <= INT32_MAX < max(abs(round(math.ldexp(v, s + 1)))
                                                        for v in (0.75, -0.001))
    assert s == 31 and coefs[0] == round(0.75 * 2**31)
    assert bound == abs(coefs[0]) * 2**31 + abs(coefs[1]) * 2**15 + 2**30
    # many large terms: int64 forces a smaller shift than int32 would
    coefs, s, bound = quantize_row(np.full(8, 0.99), [1 << 31] * 8, "row")
    assert bound <= INT64_MAX < 8 * round(0.99 * 2 ** (s + 1)) * 2**31


def test_quantize_row_rejects_nan():
    with pytest.raises(QuantizationError, match="my row"):
        quantize_row(np.array([np.nan]), [1], "my row")


def test_unexcited_state_is_refused():
    dc = dz.DiscreteController("x", np.diag([0.5, 0.5]), np.array([[1.0, 0.0], [0.0, 0.0]]),
                               np.ones((1, 2)), np.zeros((1, 2)), np.zeros((2, 1)), 1e-3)
    with pytest.raises(QuantizationError, match="never excited"):
        quantize(dc, (1e-5, 0.002), 0.1, 15000)


def test_paper_proof_and_headroom(paper_result):
    q = paper_result.quantized
    t, proof = q.tables, q.proof
    assert all(b < INT32_MAX for b in t.bounds.state)
    assert all(h >= 1.0 for h in proof.state_headroom_bits)   # scaled into (2^29, 2^30]
    assert max(t.bounds.out_acc, *t.bounds.state_acc) <= INT64_MAX
    # the accumulator bound is recomputed here from the integers alone
    nx, ny = t.nx, t.ny
    mags = [1 << 31] * nx + [1 << 15] * ny
    assert t.bounds.out_acc == sum(abs(c) * m for c, m in zip(t.out_coef, mags, strict=True)) + (
        1 << (t.out_shift - 1))
    for row, s, bound in zip(t.state_coef, t.state_shift, t.bounds.state_acc, strict=True):
        assert bound == sum(abs(c) * m for c, m in zip(row, mags + [t.force_limit_raw],
                                                         strict=True)) + (1 << (s - 1) if s else 0)


def test_paper_state_bound_is_tight(paper_result):
    """The ℓ1-worst input (sign of the impulse response, u free) drives the quantised linear
    model to within 0.2 % of the proven bound without rounding, and never above the bound."""
    q = paper_result.quantized
    t = q.tables
    qa, qg, _, _ = raw_matrices(t.state_coef, t.state_shift, t.out_coef, t.out_shift)
    w = np.array([1 << 15, 1 << 15, t.force_limit_raw], float)
    i = int(np.argmax(q.proof.state_bound))
    n = 60_000
    h, y = np.empty((n, 3)), qg.copy()
    for k in range(n):
        h[k], y = y[i], qa @ y
    x_end = float(np.sum(np.abs(h) * w))       # |x_i| at step n for w_k = sign(h_{n-1-k}) w
    rounding = l1_rows(qa, np.eye(t.nx), np.full(t.nx, 0.5)).rows[i]
    assert x_end <= q.proof.state_bound[i]
    assert x_end >= 0.998 * (q.proof.state_bound[i] / (1 + 1e-6) - rounding)


def test_tables_implement_the_float_controller(paper_result):
    """Frequency responses of the quantised tables (SI) and the float discrete controller agree
    to 0.1 % of the float gain's peak, inputs y and u."""
    fixed = tables_to_controller(paper_result.quantized.tables, paper_result.vehicle.dt)
    flt = paper_result.discrete[paper_result.firmware_controller]
    dt = paper_result.vehicle.dt

    def response(c, w):
        z = np.exp(1j * w * dt)
        g = c.C @ np.linalg.solve(z * np.eye(c.nx) - c.A, np.hstack([c.B, c.E]))
        return g + np.hstack([c.D, np.zeros((1, 1))])

    grid = np.geomspace(1e-2, np.pi / dt, 300)
    gf = np.array([response(flt, w) for w in grid])
    gq = np.array([response(fixed, w) for w in grid])
    peak = np.max(np.abs(gf), axis=0)
    assert np.all(np.abs(gq - gf) <= 1e-3 * peak)


def test_quantised_loop_within_one_percent(paper_result):
    loop, flt = paper_result.quantized_loop, paper_result.loops[paper_result.firmware_controller]
    assert loop.spectral_radius < 1 - 1e-6
    assert loop.hinf == pytest.approx(flt.hinf, rel=0.01)


def test_both_realisations_are_proven_and_the_smaller_bound_kept(paper_result):
    cands = paper_result.candidates
    assert set(cands) == {"balanced", "modal"}
    best = min(cands.values(), key=lambda c: c.proof.error_bound_raw)
    assert paper_result.quantized is best


def test_realisations_preserve_the_controller(paper_result):
    dc = paper_result.discrete["c2"]
    for r in realization.candidates(dc, np.array([0.32768, 65.536]), 1500.0):
        np.testing.assert_allclose(np.sort_complex(np.linalg.eigvals(r.A)),
                                   np.sort_complex(np.linalg.eigvals(dc.A)), atol=1e-9)


def test_measured_errors_within_the_promise(paper_result):
    promise = paper_result.promise_N
    for comp in paper_result.comparisons.values():
        assert comp.max_error_N <= promise, comp.name
    # the worst case is far from typical: step and random road stay within 8 σ of the
    # rounding-noise model (independent uniform roundings), well under 1 N
    sigma = paper_result.quantized.proof.rounding_rms_raw * paper_result.protocol.force_scale
    for name in ("step", "random_road"):
        assert paper_result.comparisons[name].max_error_N <= min(8 * sigma, 1.0), name
