"""Quarter-car and road model (Eqs. 1–8) and the linear analysis built on it, checked against
independent physics: modal frequencies, static deflection, the tyre invariant point, the road
spectrum and an RMS computed by frequency-domain integration instead of a Lyapunov equation."""

from __future__ import annotations

import math

import numpy as np
import pytest
import scipy.integrate
import scipy.signal

from codegen.analysis.closed_loop import (
    bump_peaks,
    closed_loop,
    passive_controller,
    random_road_rms,
    simulate,
)
from codegen.inputs.iso8608 import road_coefficients
from codegen.inputs.vehicle import load_vehicle
from codegen.model.quarter_car import bump_profile, quarter_car, road_noise_for_profile
from codegen.synthesis.hinf import central_controller
from codegen.synthesis.weights import weighted_plant


@pytest.fixture(scope="module")
def vehicle():
    return load_vehicle()


@pytest.fixture(scope="module")
def plant(vehicle):
    return quarter_car(vehicle, "B", 30.0)


def test_shapes_and_road_coefficients(plant, vehicle):
    assert plant.A.shape == (5, 5) and plant.Bw.shape == (5, 3) and plant.Bu.shape == (5, 1)
    assert plant.Cy.shape == (2, 5) and plant.Dyu.shape == (2, 1) and plant.Dyw.shape == (2, 3)
    assert plant.Cz.shape == (4, 5) and plant.Dzu.shape == (4, 1)
    a1, b1 = road_coefficients("B", 30.0, vehicle.n0, vehicle.nc)
    assert plant.a1 == pytest.approx(2 * math.pi * 0.01 * 30.0)
    assert plant.b1 == pytest.approx(2 * math.pi * 0.1 * math.sqrt(64e-6 * 30.0))
    assert (plant.a1, plant.b1) == (a1, b1)


def test_modes_match_the_two_mass_characteristic_polynomial(plant, vehicle):
    ms, mu, ks, cs, kt = vehicle.ms, vehicle.mu, vehicle.ks, vehicle.cs, vehicle.kt
    # det([ms s² + cs s + ks, −(cs s + ks)], [−(cs s + ks), mu s² + cs s + ks + kt]) = 0
    poly = np.polysub(np.polymul([ms, cs, ks], [mu, cs, ks + kt]), np.polymul([cs, ks], [cs, ks]))
    expected = np.sort_complex(np.append(np.roots(poly), -plant.a1))
    np.testing.assert_allclose(np.sort_complex(np.linalg.eigvals(plant.A)), expected, rtol=1e-9)


def test_constant_force_only_compresses_the_spring(plant, vehicle):
    """A steady force F on a flat road: stroke F/ks, no tyre deflection change, no motion."""
    force = 1000.0
    x = np.linalg.solve(plant.A[:4, :4], -plant.Bu[:4, 0] * force)
    np.testing.assert_allclose(x, [force / vehicle.ks, 0.0, 0.0, 0.0], atol=1e-12)


def test_outputs_are_the_normalised_constraints(plant, vehicle):
    x = np.array([0.01, 0.2, -0.003, 0.5, 0.02])
    u = 300.0
    z = plant.Cz @ x + plant.Dzu[:, 0] * u
    acc = (-vehicle.ks * x[0] - vehicle.cs * (x[1] - x[3]) + u) / vehicle.ms
    assert z[0] == pytest.approx(acc)
    assert z[1] == pytest.approx(x[0] / vehicle.s_max)
    assert z[2] == pytest.approx(vehicle.kt * x[2] / ((vehicle.ms + vehicle.mu) * vehicle.g))
    assert z[3] == pytest.approx(u / vehicle.f_max)
    y = plant.Cy @ x + plant.Dyu[:, 0] * u
    assert y == pytest.approx([x[0], acc])


def test_sensor_noise_is_the_sampled_noise_as_an_intensity(plant, vehicle):
    """A sampled white noise of RMS σ at period T ↔ continuous intensity σ²T."""
    assert plant.Dyw[0, 1] ** 2 == pytest.approx(vehicle.deflection_sensor.noise_rms ** 2
                                                 * vehicle.dt)
    assert plant.Dyw[1, 2] ** 2 == pytest.approx(vehicle.acceleration_sensor.noise_rms ** 2
                                                 * vehicle.dt)
    assert plant.Dyw[:, 0].tolist() == [0.0, 0.0]


def test_road_variance_is_that_of_the_first_order_filter(plant):
    """ż_r = −a1 z_r + (b1/√2) w_r  →  Var z_r = b1² / (4 a1), the ISO 8608 variance."""
    A, B = plant.A[4:, 4:], plant.Bw[4:, :1]
    var = -(B @ B.T) / (2 * A)
    assert var.item() == pytest.approx(plant.road_gain ** 2 / (2 * plant.a1))
    # ISO 8608: the one-sided G_d(n) = G_q n0²/(n² + nc²) integrates to π n0² G_q / (2 nc)
    assert var.item() == pytest.approx(math.pi * 0.1 ** 2 * 64e-6 / (2 * 0.01))


def test_passive_rms_matches_frequency_domain_integration(plant, vehicle):
    """RMS from the Lyapunov equation = √(∫ |H(jω)|² dω / 2π) over the road input."""
    lyap = random_road_rms(plant, passive_controller(), vehicle)

    def psd(omega: float, row: int) -> float:
        H = plant.Cz[row] @ np.linalg.solve(1j * omega * np.eye(5) - plant.A, plant.Bw[:, 0])
        return abs(H) ** 2 / (2 * math.pi)

    for row, key, scale in ((0, "body_acc_m_s2", 1.0), (1, "stroke_m", vehicle.s_max),
                            (2, "tire_load_N", vehicle.static_load)):
        pts = [0.0, 1.0, 5.0, 10.0, 40.0, 60.0, 200.0, 2000.0]
        total = sum(scipy.integrate.quad(psd, a, b, args=(row,), limit=400)[0]
                    for a, b in zip(pts, pts[1:], strict=False))
        total += scipy.integrate.quad(psd, 2000.0, np.inf, args=(row,), limit=200)[0]
        assert math.sqrt(2 * total) * scale == pytest.approx(lyap[key], rel=1e-4)
    assert lyap["force_N"] == 0.0


def test_tyre_invariant_point(plant, vehicle):
    """At ω = √(kt/mu) body acceleration per road input does not depend on the controller."""
    omega = math.sqrt(vehicle.kt / vehicle.mu)
    ctrl, _ = central_controller(weighted_plant(plant, {"stroke": 1, "tire_load": 1, "force": 1}),
                                 math.inf, "lqg", "")
    gains = []
    for c in (passive_controller(), ctrl):
        loop = closed_loop(plant, c)
        n = loop.A.shape[0]
        H = loop.C[0] @ np.linalg.solve(1j * omega * np.eye(n) - loop.A, loop.B[:, 0])
        gains.append(abs(H))
    assert gains[0] == pytest.approx(gains[1], rel=1e-9)
    # and away from it the controller does change it (so the check above is not vacuous)
    loop_p, loop_c = closed_loop(plant, passive_controller()), closed_loop(plant, ctrl)
    w = 2 * math.pi * 1.2
    hp = loop_p.C[0] @ np.linalg.solve(1j * w * np.eye(5) - loop_p.A, loop_p.B[:, 0])
    hc = loop_c.C[0] @ np.linalg.solve(1j * w * np.eye(loop_c.A.shape[0]) - loop_c.A,
                                       loop_c.B[:, 0])
    assert abs(abs(hp) / abs(hc) - 1) > 0.2


def test_bump_profile_and_its_road_state(plant):
    t = np.arange(0.0, 1.0, 1e-3)
    zr, zr_dot = bump_profile(t, 0.05, 8.0, 30.0)
    crossing = 8.0 / 30.0
    assert zr.max() == pytest.approx(0.05, rel=1e-4)
    assert t[np.argmax(zr)] == pytest.approx(crossing / 2, abs=1e-3)
    assert np.all(zr[t > crossing] == 0) and np.all(zr >= 0)
    np.testing.assert_allclose(np.gradient(zr, t)[5:260], zr_dot[5:260], atol=1e-4)
    # driving the road filter with W(t) makes its state follow the profile
    w = np.zeros((len(t), 3))
    w[:, 0] = road_noise_for_profile(plant, zr, zr_dot)
    loop = closed_loop(plant, passive_controller())
    road = simulate(type(loop)(loop.A, loop.B, np.eye(5)[4:], np.zeros((1, 3))), w, 1e-3)
    # FOH treats W as linear between 1 ms samples: 1e-4 of the bump height is the expected error
    np.testing.assert_allclose(road[:, 0], zr, atol=5e-6)


def test_bad_bump_is_rejected():
    with pytest.raises(ValueError, match="height, length and speed must be > 0"):
        bump_profile(np.zeros(3), 0.05, 0.0, 30.0)


def test_bump_peaks_against_scipy_lsim(plant, vehicle):
    """Exact first-order-hold stepping vs scipy's lsim on the 4-state car driven by ż_r."""
    peaks = bump_peaks(plant, passive_controller(), vehicle, 0.05, 8.0, 30.0, 3.0, 1e-3)
    t = np.arange(0.0, 3.0, 1e-4)
    _, zr_dot = bump_profile(t, 0.05, 8.0, 30.0)
    A4 = plant.A[:4, :4]
    B4 = np.array([[0.0], [0.0], [-1.0], [0.0]])          # d(zu − zr)/dt gets −ż_r
    C4 = plant.Cz[:3, :4] * np.array([[1.0], [vehicle.s_max], [vehicle.static_load]])
    _, z, _ = scipy.signal.lsim((A4, B4, C4, np.zeros((3, 1))), zr_dot, t)
    ref = np.max(np.abs(z), axis=0)
    assert peaks["body_acc_m_s2"] == pytest.approx(ref[0], rel=2e-3)
    assert peaks["stroke_m"] == pytest.approx(ref[1], rel=2e-3)
    assert peaks["tire_load_N"] == pytest.approx(ref[2], rel=2e-3)


def test_bump_duration_must_cover_the_crossing(plant, vehicle):
    with pytest.raises(ValueError, match="shorter than the bump"):
        bump_peaks(plant, passive_controller(), vehicle, 0.05, 8.0, 30.0, 0.2, 1e-3)


def test_unknown_road_class_is_named(vehicle):
    with pytest.raises(ValueError, match="road class 'Z'"):
        quarter_car(vehicle, "Z", 30.0)
