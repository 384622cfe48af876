"""Roads: ISO 8608 spectra, the nonstationary road's speed dependence, bump shapes, CSV profiles."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.signal import welch

from codegen.inputs.iso8608 import road_coefficients, roughness
from hil.sim import scenarios
from hil.sim.road import (
    ArcBump,
    CosineBump,
    Motion,
    RandomProfile,
    Road,
    RoadError,
    read_profile_csv,
)


def test_random_road_psd_follows_iso_8608(vehicle):
    """Spatial PSD of a 12 km class C road against G_q (n/n_0)⁻² in octave bands (0.1-3 m⁻¹)."""
    profile = RandomProfile("C", vehicle.n0, vehicle.nc)
    ds = 0.03
    positions = np.arange(400_000) * ds
    z = profile.heights(positions, np.random.default_rng(7))
    n, g = welch(z, fs=1 / ds, nperseg=16384)
    for lo in (0.1, 0.2, 0.4, 0.8, 1.6):
        band = (n >= lo) & (n < 2 * lo)
        iso = roughness("C") * (n[band] / vehicle.n0) ** -2
        ratio = np.mean(g[band]) / np.mean(iso)
        # Filtered-noise law n0²/(n² + nc²) is within 1 % of the ISO power law above n0;
        # the estimate's own scatter over ≥ 150 averaged bins x 48 segments is ~1 %.
        assert ratio == pytest.approx(1.0, abs=0.05), (lo, ratio)


def test_random_road_variance_and_class_scaling(vehicle):
    profile_b = RandomProfile("B", vehicle.n0, vehicle.nc)
    profile_d = RandomProfile("D", vehicle.n0, vehicle.nc)
    positions = np.arange(200_000) * 0.5  # 100 km: ~6000 correlation lengths (16 m)
    zb = profile_b.heights(positions, np.random.default_rng(3))
    zd = profile_d.heights(positions, np.random.default_rng(3))
    # σ² = ∫ G_q n0²/(n² + nc²) dn = π n0² G_q / (2 nc); 6000 lengths: ±2 % (1 σ ≈ 1.8 %)
    assert np.var(zb) == pytest.approx(profile_b.sigma ** 2, rel=0.06)
    # Each class has 4x the PSD of the one before: same noise, heights exactly 4x (2 classes up).
    np.testing.assert_allclose(zd, 4 * zb, rtol=1e-12)


def test_time_domain_form_matches_eq_6(vehicle):
    """At speed v the road obeys Eq. 6 with codegen's (a1, b1): stationary variance b1²/(4 a1)
    (unit one-sided white noise), one-step decay e^{−a1 T}."""
    profile = RandomProfile("B", vehicle.n0, vehicle.nc)
    v = 30.0
    a1, b1 = road_coefficients("B", v, vehicle.n0, vehicle.nc)
    assert profile.sigma ** 2 == pytest.approx(b1 ** 2 / (4 * a1), rel=1e-12)
    t = np.arange(300_000) * vehicle.dt
    z = Road(profile, Motion(v)).sample(t, seed=5)
    lag1 = np.mean(z[1:] * z[:-1]) / np.mean(z * z)
    # lag-1 autocorrelation e^{−a1 T} = 0.99812; estimate ±2e-5 over 300 s of road
    assert lag1 == pytest.approx(math.exp(-a1 * vehicle.dt), abs=2e-4)


def test_nonstationary_road_increments_grow_with_speed(vehicle):
    """v = v0 + a t: the one-step increment variance is 2σ²(1 − e^{−Ω_c v T}), ∝ v at this T."""
    profile = RandomProfile("B", vehicle.n0, vehicle.nc)
    motion = Motion(10.0, 3.0)
    dt = vehicle.dt
    t = np.arange(10_001) * dt
    runs = np.array([Road(profile, motion).sample(t, seed) for seed in range(40)])
    inc = np.diff(runs, axis=1) ** 2
    omega_c = 2 * math.pi * vehicle.nc
    measured = []
    for t0 in (0.0, 5.0, 9.0):  # speeds 10, 25, 37 m/s
        window = slice(int(t0 / dt), int((t0 + 1.0) / dt))
        ds = np.diff(motion.position(t))[window]
        expected = np.mean(2 * profile.sigma ** 2 * (1 - np.exp(-omega_c * ds)))
        got = float(np.mean(inc[:, window]))
        assert got == pytest.approx(expected, rel=0.03), t0  # 40 000 samples: ±0.7 %
        measured.append(got)
    assert measured[2] / measured[0] == pytest.approx(motion.speed(9.5) / motion.speed(0.5),
                                                      rel=0.05)


def test_seed_makes_roads_repeatable(vehicle):
    road = scenarios.build("class-c-accel", vehicle).road
    t = np.arange(2000) * vehicle.dt
    np.testing.assert_array_equal(road.sample(t, 11), road.sample(t, 11))
    assert not np.allclose(road.sample(t, 11), road.sample(t, 12))


def test_cosine_bump_is_eq_30(vehicle):
    sc = scenarios.build("bump", vehicle)
    t = np.arange(2000) * vehicle.dt
    z = sc.road.sample(t, 0)
    am, length, u = 0.05, 8.0, 30.0
    eq30 = np.where(t <= length / u, am / 2 * (1 - np.cos(2 * np.pi * u * t / length)), 0.0)
    np.testing.assert_allclose(z, eq30, atol=1e-15)
    assert z.max() == pytest.approx(am, rel=1e-4)


def test_arc_bump_is_a_circular_arc():
    bump = ArcBump(0.1, 0.4, start=1.0)
    assert bump.radius == pytest.approx(0.25)
    s = np.linspace(0.0, 2.0, 20001)
    z = bump.heights(s, np.random.default_rng(0))
    on = (s >= 1.0) & (s <= 1.4)
    assert np.all(z[~on] == 0)
    centre_height = bump.radius - bump.amplitude  # circle centre below the road surface
    dist = np.hypot(s[on] - 1.2, z[on] + centre_height)
    np.testing.assert_allclose(dist, bump.radius, rtol=1e-12)
    assert z.max() == pytest.approx(0.1, rel=1e-9)
    ends = bump.heights(np.array([1.0, 1.4]), np.random.default_rng(0))
    np.testing.assert_allclose(ends, 0.0, atol=1e-12)


@pytest.mark.parametrize("which, speed, amp, length", [(1, 30, 0.1, 0.4), (2, 30, 0.1, 0.3),
                                                        (3, 40, 0.15, 0.4)])
def test_speed_bumps_follow_table_1(vehicle, which, speed, amp, length):
    sc = scenarios.build(f"speed-bump-{which}", vehicle)
    arc, random = sc.road.profile.parts
    assert (arc.amplitude, arc.length) == (amp, length)
    assert sc.road.motion.v0 == pytest.approx(speed / 3.6)
    assert random.road_class == "B" and sc.judge == "peak"


def test_bad_bumps_and_motions_are_named():
    with pytest.raises(RoadError, match="amplitude"):
        CosineBump(-0.05, 8.0)
    with pytest.raises(RoadError, match="A <= L/2"):
        ArcBump(0.3, 0.4)
    with pytest.raises(RoadError, match="speed v0"):
        Motion(0.0)
    with pytest.raises(RoadError, match="acceleration"):
        Motion(10.0, -1.0)
    with pytest.raises(RoadError, match="road class 'Z'"):
        RandomProfile("Z", 0.1, 0.01)


def test_csv_profile_read_and_interpolated(tmp_path, vehicle):
    path = tmp_path / "road.csv"
    path.write_text("distance_m,height_m\n0,0\n1,0.01\n\n3,-0.01\n")
    prof = read_profile_csv(path)
    z = prof.heights(np.array([0.0, 0.5, 2.0, 3.0]), np.random.default_rng(0))
    np.testing.assert_allclose(z, [0.0, 0.005, 0.0, -0.01])
    sc = scenarios.build("csv", vehicle, road_csv=path, speed=2.0)
    assert sc.name == "csv-road" and sc.duration == pytest.approx(1.5)


@pytest.mark.parametrize("text, where", [
    ("", r":1: header"),
    ("dist,height\n0,0\n1,0\n", r":1: header"),
    ("distance_m,height_m\n0,0\n1,abc\n", r":3: column height_m: not a number: 'abc'"),
    ("distance_m,height_m\n0,0\nx,0\n", r":3: column distance_m: not a number"),
    ("distance_m,height_m\n0,0\n1,0,5\n", r":3: need 2 columns"),
    ("distance_m,height_m\n0,0\n2,0\n1,0\n", r":4: column distance_m: must increase"),
    ("distance_m,height_m\n0,0\n1,nan\n", r":3: column height_m: must be finite"),
    ("distance_m,height_m\n0,0\n", r": need at least 2 data rows"),
])
def test_csv_errors_name_file_line_and_column(tmp_path, text, where):
    path = tmp_path / "bad.csv"
    path.write_text(text)
    with pytest.raises(RoadError, match="bad.csv" + where.replace("(", r"\(")):
        read_profile_csv(path)


def test_csv_missing_or_too_short(tmp_path):
    with pytest.raises(RoadError, match="nope.csv: cannot read"):
        read_profile_csv(tmp_path / "nope.csv")
    path = tmp_path / "short.csv"
    path.write_text("distance_m,height_m\n0,0\n10,0\n")
    with pytest.raises(RoadError, match="short.csv: profile is 10 m long but the run travels"):
        read_profile_csv(path).heights(np.array([0.0, 12.0]), np.random.default_rng(0))


def test_load_scenarios(vehicle):
    payload = scenarios.build("payload-step", vehicle)
    assert payload.load.payload_kg == scenarios.PAYLOAD_KG and payload.load.payload_at_s == 2.0
    assert payload.load.body_force(1.999, vehicle.g) == 0.0
    assert payload.load.body_force(2.0, vehicle.g) == pytest.approx(-100.0 * vehicle.g)
    assert payload.duration > payload.load.payload_at_s + 2 * payload.load.settle_s
    braking = scenarios.build("body-force", vehicle)
    plateau = braking.load.force_at_s + braking.load.ramp_s + 1.0
    assert braking.load.body_force(plateau, vehicle.g) == pytest.approx(
        -0.3 * vehicle.g * vehicle.ms)
    assert braking.load.added_mass(plateau) == 0.0
    assert braking.load.body_force(braking.duration - 1e-3, vehicle.g) == 0.0
    for sc in (payload, braking):
        assert sc.judge == "peak" and sc.road.profile.road_class == "B"
        assert sc.name in scenarios.names()
