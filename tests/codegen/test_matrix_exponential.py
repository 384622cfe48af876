"""codegen.analysis.matrix_exponential.expm against scipy.linalg.expm and closed forms."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.linalg

from codegen.analysis.matrix_exponential import expm


def rel_err(ours: np.ndarray, ref: np.ndarray) -> float:
    return float(np.linalg.norm(ours - ref) / np.linalg.norm(ref))


@pytest.mark.parametrize("scale", [1e-8, 1e-3, 0.3, 1.0, 7.0, 60.0])
def test_random_matrices_against_scipy(scale):
    rng = np.random.default_rng(round(scale * 1e3) % 2**32)
    for n in (1, 2, 5, 14, 25):
        m = rng.standard_normal((n, n)) * scale / np.sqrt(n)
        assert rel_err(expm(m), scipy.linalg.expm(m)) <= 1e-12 * max(1.0, scale), (n, scale)


def test_stiff_stable_and_non_normal_against_scipy():
    """Poles from 0.1 to 1e4 rad/s over 1 ms with strong coupling (a quarter car's tyre mode and an
    observer's fast poles are of this kind)."""
    rng = np.random.default_rng(7)
    q, _ = np.linalg.qr(rng.standard_normal((8, 8)))
    t = np.triu(rng.standard_normal((8, 8)) * 50, 1) - np.diag(np.logspace(-1, 4, 8))
    m = q @ t @ q.T * 1e-3
    assert rel_err(expm(m), scipy.linalg.expm(m)) <= 1e-12


def test_closed_forms():
    w = 3.0
    np.testing.assert_allclose(expm(np.array([[0.0, w], [-w, 0.0]])),
                               [[np.cos(w), np.sin(w)], [-np.sin(w), np.cos(w)]],
                               rtol=0, atol=1e-15)
    n = np.triu(np.arange(1.0, 17.0).reshape(4, 4), 1)
    np.testing.assert_allclose(expm(n), np.eye(4) + n + n @ n / 2 + n @ n @ n / 6, rtol=1e-15)
    np.testing.assert_allclose(expm(np.diag([-2.0, 0.0, 5.0])), np.diag(np.exp([-2.0, 0.0, 5.0])),
                               rtol=1e-14)
    assert expm(np.zeros((0, 0))).shape == (0, 0)


def test_the_discretisations_of_the_paper_car_against_scipy(paper_result):
    from codegen.analysis.discretize import hold_equivalent

    plant, ctrl = paper_result.design.plant, paper_result.design.controllers["c1"]
    dt = paper_result.vehicle.dt
    for a, b in ((plant.A, plant.Bu), (ctrl.A, ctrl.By)):
        n, m = b.shape
        big = np.zeros((n + m, n + m))
        big[:n, :n], big[:n, n:] = a, b
        assert rel_err(expm(big * dt), scipy.linalg.expm(big * dt)) <= 1e-13
        phi, _, _, gam = hold_equivalent(a, np.zeros((n, 0)), b, dt)
        ref = scipy.linalg.expm(big * dt)
        assert rel_err(phi, ref[:n, :n]) <= 1e-13 and rel_err(gam, ref[:n, n:]) <= 1e-13


@pytest.mark.parametrize("bad", [np.zeros((2, 3)), np.zeros(3), np.zeros((4, 2, 3)),
                                 np.array([[np.nan]]), np.array([[np.inf, 0.0], [0.0, 1.0]])])
def test_bad_matrices_are_refused(bad):
    with pytest.raises(ValueError, match="expm: "):
        expm(bad)


def test_a_stack_gives_each_matrix_its_own_result():
    rng = np.random.default_rng(3)
    stack = rng.standard_normal((7, 9, 9)) * rng.uniform(0.01, 20.0, (7, 1, 1))
    together = expm(stack)
    for one, alone in zip(together, stack, strict=True):
        np.testing.assert_array_equal(one, expm(alone))
        assert rel_err(one, scipy.linalg.expm(alone)) <= 1e-12
