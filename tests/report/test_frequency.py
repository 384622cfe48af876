"""The sampled loop's road responses against an independent continuous-time formula."""

from __future__ import annotations

import numpy as np

from codegen.inputs.vehicle import load_vehicle
from report import frequency


def _passive_continuous(v, f_hz: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Quarter car from road height zr: (ms s² + cs s + ks) zs = (cs s + ks) zu and
    (mu s² + cs s + ks + kt) zu = (cs s + ks) zs + kt zr, solved per frequency."""
    s = 2j * np.pi * f_hz
    c = v.cs * s + v.ks
    det = (v.ms * s**2 + c) * (v.mu * s**2 + c + v.kt) - c * c
    zs = c * v.kt / det
    zu = (v.ms * s**2 + c) * v.kt / det
    return np.abs(zs - zu), np.abs(s**2 * zs)


def test_passive_matches_the_continuous_quarter_car():
    v = load_vehicle()
    f = np.array([0.5, 1.2, 3.0, 9.0, 20.0])
    passive = frequency.discrete_controller(
        "passive", {"A": [], "B": [], "C": [], "D": [[0, 0]], "E": []}, v.dt)
    got = frequency.road_responses(v, passive, f)
    defl, acc = _passive_continuous(v, f)
    # ZOH at 1 kHz: a fraction of a per cent below 25 Hz
    np.testing.assert_allclose(got["susp_defl"], defl, rtol=0.02)
    np.testing.assert_allclose(got["body_acc"], acc, rtol=0.02)


def test_feedback_changes_the_response():
    v = load_vehicle()
    f = np.array([1.2])
    stiff = frequency.discrete_controller(
        "p", {"A": [], "B": [], "C": [], "D": [[-20000.0, 0.0]], "E": []}, v.dt)
    free = frequency.discrete_controller(
        "passive", {"A": [], "B": [], "C": [], "D": [[0, 0]], "E": []}, v.dt)
    assert frequency.road_responses(v, stiff, f)["susp_defl"][0] < \
        0.8 * frequency.road_responses(v, free, f)["susp_defl"][0]
