"""Metrics on signals whose answers are known in closed form."""

from __future__ import annotations

import math

import numpy as np
import pytest

from hil.sim import metrics


def test_rms_and_peak_of_a_sine():
    t = np.arange(10_000) * 1e-3
    x = 3.0 * np.sin(2 * np.pi * 5.0 * t) + 0.5
    assert metrics.rms(x) == pytest.approx(math.sqrt(4.5 + 0.25), rel=1e-9)
    assert metrics.peak(x) == pytest.approx(3.5, rel=1e-6)
    assert metrics.peak(-x) == pytest.approx(3.5, rel=1e-6)


def test_bad_signals_are_refused():
    with pytest.raises(ValueError, match="empty"):
        metrics.rms(np.array([]))
    with pytest.raises(ValueError, match="non-finite"):
        metrics.peak(np.array([0.0, np.nan]))


def levels(defl, load, force):
    return {"body_acc": 1.0, "susp_defl": defl, "tire_defl": 0.0, "tire_load": load,
            "force": force}


def test_constraints_on_three_rms_and_on_peaks(vehicle):
    limit_load = vehicle.static_load  # 360 kg · 9.81 = 3531.6 N
    ok = levels(vehicle.s_max / 3 * 0.99, limit_load / 3 * 0.99, vehicle.f_max / 3)
    bad = levels(vehicle.s_max / 3 * 1.01, limit_load / 3 * 1.01, vehicle.f_max / 3 * 1.01)
    assert metrics.constraints(ok, bad, vehicle, "3rms") == {
        "stroke_ok": True, "tire_load_ok": True, "force_ok": True, "judged_on": "3rms"}
    assert metrics.constraints(bad, ok, vehicle, "3rms") == {
        "stroke_ok": False, "tire_load_ok": False, "force_ok": False, "judged_on": "3rms"}
    peaks_bad = levels(0.081, limit_load, vehicle.f_max)
    verdict = metrics.constraints(ok, peaks_bad, vehicle, "peak")
    # tyre load must stay strictly below the static load; a force clamped at F_max is allowed
    assert verdict == {"stroke_ok": False, "tire_load_ok": False, "force_ok": True,
                       "judged_on": "peak"}
    with pytest.raises(ValueError, match="judge"):
        metrics.constraints(ok, ok, vehicle, "mean")


def test_psd_of_white_noise_and_a_sine():
    dt = 1e-3
    rng = np.random.default_rng(2)
    sigma = 0.7
    x = sigma * rng.standard_normal(200_000)
    f, p = metrics.body_acc_psd(x, dt)
    # one-sided level of white noise: 2 σ² dt; Parseval: ∫ PSD df = variance
    assert np.median(p[1:-1]) == pytest.approx(2 * sigma**2 * dt, rel=0.05)
    assert np.trapezoid(p, f) == pytest.approx(np.var(x), rel=0.02)
    t = np.arange(40_000) * dt
    f, p = metrics.body_acc_psd(np.sin(2 * np.pi * 12.5 * t), dt)
    assert f[np.argmax(p)] == pytest.approx(12.5, abs=0.25)
    assert f[1] - f[0] == pytest.approx(0.25)


def test_relative_error():
    assert metrics.relative_error(1.01, 1.0) == pytest.approx(0.01)
    assert metrics.relative_error(0.0, 0.0) == 0.0
    assert metrics.relative_error(1.0, 0.0) == math.inf
