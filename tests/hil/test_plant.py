"""The bench's quarter-car against an independent ODE integration and the passive TF."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from hil.sim.plant import QuarterCar, discretise


def rhs(vehicle, fa: float, zr_dot: float):
    """Eqs. 1-2 written out again in absolute heights [zs, żs, zu, żu] with the road as a ramp."""
    ms, mu, ks, cs, kt = vehicle.ms, vehicle.mu, vehicle.ks, vehicle.cs, vehicle.kt

    def f(t, s, zr0, t0):
        zs, vs, zu, vu = s
        zr = zr0 + zr_dot * (t - t0)
        spring = ks * (zs - zu) + cs * (vs - vu)
        return [vs, (-spring + fa) / ms, vu, (spring - kt * (zu - zr) - fa) / mu]
    return f


@pytest.mark.parametrize("substeps", [1, 3])
def test_matches_solve_ivp_with_held_force_and_linear_road(vehicle, substeps):
    """Exact discretisation = a tight-tolerance RK integration of the same piecewise inputs."""
    car = QuarterCar(vehicle, substeps)
    period = vehicle.dt
    n = 400
    h = period / substeps
    t_fine = np.arange(n * substeps + 1) * h
    road = 0.03 * (1 - np.cos(2 * np.pi * 2.0 * t_fine)) + 0.004 * np.sin(2 * np.pi * 37.0 * t_fine)
    force = 800.0 * np.sin(2 * np.pi * 3.0 * np.arange(n) * period) + 300.0 * (np.arange(n) > 150)
    state = np.array([road[0], 0.0, road[0], 0.0])  # at rest on the road
    worst = 0.0
    for k in range(n):
        car.advance(float(force[k]), road[k * substeps:(k + 1) * substeps + 1])
        for j in range(substeps):
            i = k * substeps + j
            slope = (road[i + 1] - road[i]) / h
            sol = solve_ivp(rhs(vehicle, float(force[k]), slope), (t_fine[i], t_fine[i + 1]),
                            state, args=(road[i], t_fine[i]), method="DOP853", rtol=1e-12,
                            atol=1e-14)
            state = sol.y[:, -1]
        zs, vs, zu, vu = state
        expected = np.array([zs - zu, vs, zu - road[(k + 1) * substeps], vu])
        worst = max(worst, float(np.max(np.abs(car.x - expected) / np.array([1e-3, 1e-2, 1e-3,
                                                                             1e-2]))))
    # Errors relative to 1 mm / 1 cm/s: the two integrations agree to far below any measurable.
    assert worst < 1e-7


def passive_transmissibility(vehicle, f_hz: float) -> complex:
    """Z̈s/Zr of the passive quarter car, from the textbook fourth-order transfer function."""
    ms, mu, ks, cs, kt = vehicle.ms, vehicle.mu, vehicle.ks, vehicle.cs, vehicle.kt
    s = 2j * math.pi * f_hz
    num = kt * (cs * s + ks)
    den = (ms * mu * s**4 + (ms + mu) * cs * s**3 + (ms * kt + (ms + mu) * ks) * s**2
           + kt * cs * s + kt * ks)
    return s * s * num / den


@pytest.mark.parametrize("f_hz", [0.7, 1.3, 4.0, 9.5, 25.0])
def test_passive_response_matches_transfer_function(vehicle, f_hz):
    car = QuarterCar(vehicle)
    period = vehicle.dt
    # The start-up transient decays with the body mode (time constant ≈ 0.6 s): wait 8 s.
    n_settle = int(round(max(8.0, 12 / f_hz) / period))
    n_fit = int(round(10 / f_hz / period))
    t = np.arange(n_settle + n_fit + 1) * period
    road = 0.01 * np.sin(2 * np.pi * f_hz * t)
    acc = np.empty(n_settle + n_fit)
    for k in range(acc.size):
        acc[k] = car.body_acc(0.0)
        car.advance(0.0, road[k:k + 2])
    tk = t[n_settle:-1]
    basis = np.column_stack([np.sin(2 * np.pi * f_hz * tk), np.cos(2 * np.pi * f_hz * tk),
                             np.ones_like(tk)])
    (a_sin, a_cos, _), *_ = np.linalg.lstsq(basis, acc[n_settle:], rcond=None)
    measured = complex(a_sin, a_cos) / 0.01  # response to sin: Im/Re parts of H
    expected = passive_transmissibility(vehicle, f_hz)
    # What is left is the first-order hold of the sampled sine road, about (ωT)²/12 in amplitude.
    foh = (2 * math.pi * f_hz * period) ** 2 / 12
    assert abs(measured - expected) / abs(expected) < 1.2 * foh + 1e-5


def test_body_acc_includes_the_applied_force(vehicle):
    car = QuarterCar(vehicle)
    assert car.body_acc(150.0) == pytest.approx(150.0 / vehicle.ms)
    car.advance(150.0, np.zeros(2))
    x = car.x
    expected = (-vehicle.ks * x[0] - vehicle.cs * (x[1] - x[3]) + 150.0) / vehicle.ms
    assert car.body_acc(150.0) == pytest.approx(expected)


def test_bad_arguments_are_named(vehicle):
    with pytest.raises(ValueError, match="substeps"):
        QuarterCar(vehicle, 0)
    with pytest.raises(ValueError, match="plant step h"):
        discretise(np.eye(2), np.ones((2, 1)), -1.0)
    with pytest.raises(ValueError, match="road: need 2 heights"):
        QuarterCar(vehicle).advance(0.0, np.zeros(3))
