"""The bench's quarter-car against an independent ODE integration and the passive TF; the
actuator, body loads and the nonlinear plant (lift-off, bump stops, rate limit)."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from codegen.inputs.vehicle import Actuator
from hil.sim import metrics, scenarios
from hil.sim.plant import (
    STOP_STIFFNESS_RATIO,
    BodyLoad,
    NonlinearQuarterCar,
    PlantError,
    PlantSpec,
    QuarterCar,
    discretise,
)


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


# ---- actuator, body loads and the nonlinear plant ----------------------------------------------



def drive(car, forces, road):
    """Step ``car`` with the commands ``forces`` over ``road`` (one height per period + 1)."""
    s = car.substeps
    rec = []
    for k, u in enumerate(forces):
        rec.append(car.outputs(float(u)))
        car.advance(float(u), road[k * s:(k + 1) * s + 1])
    return np.array(rec)


def test_nonlinear_plant_equals_the_linear_one_while_in_contact_and_inside_the_stops(vehicle):
    """No lift-off, no stop contact, no rate limit: RK4 reproduces the exact step (and the lag)."""
    n = 3000
    t = np.arange(n + 1) * vehicle.dt
    road = 0.01 * np.sin(2 * np.pi * 1.5 * t) + 0.002 * np.sin(2 * np.pi * 11.0 * t)
    forces = 400.0 * np.sin(2 * np.pi * 2.0 * t[:-1])
    for act in (Actuator(), Actuator(bandwidth_hz=20.0, delay_samples=2)):
        lin = drive(PlantSpec(vehicle, "linear", act).build(), forces, road)
        nl = drive(PlantSpec(vehicle, "nonlinear", act).build(), forces, road)
        assert np.all(nl[:, 5] > 0) and np.all(np.abs(nl[:, 1]) < vehicle.s_max)
        scale = np.abs(lin).max(axis=0) + 1e-12
        assert np.max(np.abs(nl - lin) / scale) < 2e-6


def absolute_rhs(v, fa, zr0, zr_dot, t0, k_stop):
    """Independent model: absolute heights above the road datum, gravity, preloaded spring."""
    ds, dt_ = v.ms * v.g / v.ks, (v.ms + v.mu) * v.g / v.kt  # static compressions

    def f(t, s):
        zs, vs, zu, vu = s
        zr = zr0 + zr_dot * (t - t0)
        defl = zs - zu  # from the static equilibrium
        spring = v.ks * (ds - defl) + v.cs * (vu - vs)          # pushes the body up
        stop = k_stop * max(0.0, abs(defl) - v.s_max) * np.sign(defl)
        tyre = max(0.0, v.kt * (dt_ - (zu - zr)))               # only pushes
        return [vs, (spring - stop + fa) / v.ms - v.g, vu,
                (-spring + stop - fa + tyre) / v.mu - v.g]
    return f


def test_nonlinear_plant_against_an_absolute_model_with_lift_off_and_stops(vehicle):
    """Speed bump III: the wheel leaves the ground and the stops are hit; solve_ivp agrees."""
    sc = scenarios.build("speed-bump-3", vehicle)
    sub = 4
    n = 1200
    h = vehicle.dt / sub
    t = np.arange(n * sub + 1) * h
    road = sc.road.sample(t, 0)
    car = NonlinearQuarterCar(vehicle, sub)
    forces = 600.0 * np.sin(2 * np.pi * 1.0 * t[:-1:sub])
    state = np.array([road[0], 0.0, road[0], 0.0])
    worst = 0.0
    lifted = hit = False
    for k in range(n):
        car.advance(float(forces[k]), road[k * sub:(k + 1) * sub + 1])
        for j in range(sub):
            i = k * sub + j
            sol = solve_ivp(absolute_rhs(vehicle, float(forces[k]), road[i],
                                         (road[i + 1] - road[i]) / h, t[i],
                                         STOP_STIFFNESS_RATIO * vehicle.ks),
                            (t[i], t[i + 1]), state, method="DOP853", rtol=1e-10, atol=1e-12)
            state = sol.y[:, -1]
        zs, vs, zu, vu = state
        expected = np.array([zs - zu, vs, zu - road[(k + 1) * sub], vu])
        worst = max(worst, float(np.max(np.abs(car.x - expected) / [1e-3, 1e-2, 1e-3, 1e-2])))
        _, _, _, _, _, tyre, stop = car.outputs(0.0)
        lifted |= tyre == 0.0
        hit |= stop != 0.0
    assert lifted and hit
    # Errors relative to 1 mm / 1 cm/s: RK4 across the kinks of contact and stop, well below 1 %.
    assert worst < 1e-2, worst


def test_tyre_only_pushes_and_the_stop_acts_only_beyond_the_stroke(vehicle):
    sc = scenarios.build("speed-bump-3", vehicle)
    n = 3000
    road = sc.road.sample(np.arange(n + 1) * vehicle.dt, 0)
    nl = drive(NonlinearQuarterCar(vehicle), np.zeros(n), road)
    lin = drive(PlantSpec(vehicle).build(), np.zeros(n), road)
    defl, tyre, stop = nl[:, 1], nl[:, 5], nl[:, 6]
    assert tyre.min() == 0.0 and np.all(tyre >= 0.0)
    assert lin[:, 5].min() < 0  # the linear tyre pulls the wheel down there
    beyond = np.abs(defl) > vehicle.s_max
    assert beyond.any() and np.all(stop[~beyond] == 0.0)
    np.testing.assert_allclose(np.abs(stop[beyond]), STOP_STIFFNESS_RATIO * vehicle.ks
                               * (np.abs(defl[beyond]) - vehicle.s_max), rtol=1e-12)
    assert np.all(np.sign(stop[beyond]) == np.sign(defl[beyond]))
    ev = metrics.events({"tire_force": tyre, "susp_defl": defl, "stop_force": stop},
                        vehicle.dt, vehicle.s_max)
    assert ev["liftoff_s"] > 0.01 and ev["liftoff_events"] >= 1 and ev["bump_stop_hits"] >= 1
    # dynamic tyre load = static load − contact force: exactly the static load while airborne
    assert nl[tyre == 0.0, 3] == pytest.approx(vehicle.static_load)


def test_at_rest_the_nonlinear_plant_stays_at_its_static_equilibrium(vehicle):
    car = NonlinearQuarterCar(vehicle)
    drive(car, np.zeros(500), np.full(501, 0.03))
    assert np.abs(car.x).max() < 1e-12
    assert car.outputs(0.0)[5] == pytest.approx(vehicle.static_load)


def test_delay_saturation_lag_and_rate_limit(vehicle):
    road = np.zeros(201)
    step = np.full(200, 5000.0)  # beyond F_max: saturated to it
    d = drive(PlantSpec(vehicle, actuator=Actuator(delay_samples=3)).build(), step, road)
    np.testing.assert_array_equal(d[:, 4], [0.0] * 3 + [vehicle.f_max] * 197)
    tau = 1 / (2 * math.pi * 20.0)
    lag = drive(PlantSpec(vehicle, actuator=Actuator(bandwidth_hz=20.0)).build(), step, road)
    t = np.arange(200) * vehicle.dt
    np.testing.assert_allclose(lag[:, 4], vehicle.f_max * (1 - np.exp(-t / tau)), rtol=1e-9)
    rate = 5e4  # N/s: with the 20 Hz lag the ramp lasts until |error| <= R tau = 398 N
    for bw in (math.inf, 20.0):
        spec = PlantSpec(vehicle, "nonlinear", Actuator(bandwidth_hz=bw, force_rate_limit=rate))
        f = drive(spec.build(), step, road)[:, 4]
        assert np.max(np.diff(f)) <= rate * vehicle.dt * (1 + 1e-12)
        assert f[-1] == pytest.approx(vehicle.f_max, rel=1e-3)
    assert f[5] == pytest.approx(5 * vehicle.dt * rate)  # the lag is still far behind: ramp
    with pytest.raises(PlantError, match="needs --plant nonlinear"):
        PlantSpec(vehicle, "linear", Actuator(force_rate_limit=rate))
    with pytest.raises(PlantError, match="--plant: must be one of"):
        PlantSpec(vehicle, "quadratic")


@pytest.mark.parametrize("kind", ["linear", "nonlinear"])
def test_payload_moves_the_static_equilibrium_by_its_weight(vehicle, kind):
    dm = 80.0
    load = BodyLoad(payload_kg=dm, payload_at_s=0.5)
    car = PlantSpec(vehicle, kind).build(1, load)
    n = 12000
    out = drive(car, np.zeros(n), np.zeros(n + 1))
    assert np.abs(out[:500, 1]).max() == 0.0  # nothing before the payload
    assert out[-1, 1] == pytest.approx(-dm * vehicle.g / vehicle.ks, rel=1e-4)
    assert out[-1, 2] == pytest.approx(-dm * vehicle.g / vehicle.kt, rel=1e-4)
    assert out[-1, 3] == pytest.approx(0.0, abs=1e-3 * vehicle.static_load)  # dynamic load 0
    assert out[-1, 5] == pytest.approx(vehicle.static_load + dm * vehicle.g, rel=1e-6)
    # right after the step the body falls at g·Δm/(ms + Δm)
    assert out[500, 0] == pytest.approx(-dm * vehicle.g / (vehicle.ms + dm), rel=1e-9)


def test_body_force_trapezoid():
    load = BodyLoad(force_N=-900.0, force_at_s=1.0, ramp_s=0.5, hold_s=2.0, settle_s=1.0)
    f = [load.body_force(t, 9.81) for t in (0.9, 1.25, 1.5, 3.0, 3.75, 4.0, 5.0)]
    assert f == pytest.approx([0.0, -450.0, -900.0, -900.0, -450.0, 0.0, 0.0])
    assert load.windows(6.0) == ((0.0, 1.0), (2.5, 3.5))
    assert load.static_force(9.81) == -900.0


def test_the_nonlinear_plant_refuses_a_step_too_coarse_for_rk4(vehicle):
    stiff = dataclasses.replace(vehicle, kt=vehicle.kt * 200)  # omega h = 0.79
    with pytest.raises(PlantError, match="--substeps"):
        NonlinearQuarterCar(stiff)
    NonlinearQuarterCar(stiff, substeps=2)
