"""Sensor models: DBC scaling, quantisation, saturation at full scale, noise and bias."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from codegen.inputs.protocol import load_database
from codegen.inputs.vehicle import parse_vehicle
from hil.sim.sensors import SensorError, SensorModel, SensorSet


def test_scaling_comes_from_the_dbc(vehicle):
    sensors = SensorSet.from_vehicle(vehicle)
    assert (sensors.deflection.signal, sensors.deflection.scale) == ("SuspDefl", 1e-5)
    assert (sensors.acceleration.signal, sensors.acceleration.scale) == ("BodyAcc", 0.002)
    assert (sensors.deflection.raw_min, sensors.deflection.raw_max) == (-32768, 32767)
    assert sensors.deflection.full_scale == vehicle.deflection_sensor.full_scale


def test_quantisation_rounds_to_the_nearest_count(vehicle):
    acc = SensorSet.from_vehicle(vehicle).acceleration
    values = np.linspace(-39.9, 39.9, 4001)
    readings = np.array([acc.read(float(v), 0.0)[1] for v in values])
    assert np.max(np.abs(readings - values)) <= 0.001 + 1e-12  # half a count of 0.002
    counts = readings / 0.002
    np.testing.assert_allclose(counts, np.round(counts), atol=1e-9)


def test_readings_are_what_the_frame_carries(vehicle):
    """The reading's count is exactly what cantools encodes into SensorFrame and decodes back."""
    sensors = SensorSet.from_vehicle(vehicle)
    msg = load_database().get_message_by_name("SensorFrame")
    rng = np.random.default_rng(1)
    for defl_true, acc_true in rng.uniform([-0.12, -45], [0.12, 45], size=(200, 2)):
        d_raw, d = sensors.deflection.read(float(defl_true), 0.0)
        a_raw, a = sensors.acceleration.read(float(acc_true), 0.0)
        data = msg.encode({"SensorCRC": 0, "SensorCounter": 0, "SuspDefl": d, "BodyAcc": a})
        raw = msg.decode(data, scaling=False)
        assert (raw["SuspDefl"], raw["BodyAcc"]) == (d_raw, a_raw)


def test_saturates_at_full_scale(vehicle):
    sensors = SensorSet.from_vehicle(vehicle)
    assert sensors.deflection.read(0.5, 0.0) == (10000, pytest.approx(0.1))
    assert sensors.deflection.read(-0.5, 0.0) == (-10000, pytest.approx(-0.1))
    assert sensors.acceleration.read(1e4, 0.0) == (20000, pytest.approx(40.0))
    assert sensors.acceleration.read(-39.0, -5.0) == (-20000, pytest.approx(-40.0))  # noise too


def test_noise_and_bias_statistics(vehicle):
    base = SensorSet.from_vehicle(vehicle)
    biased = SensorSet.from_vehicle(vehicle, defl_bias=0.001, acc_bias=-0.3)
    noise = base.noise(100_000, seed=4)
    err = np.array([biased.acceleration.read(1.234, float(n))[1] - 1.234 for n in noise[:, 1]])
    # noise RMS 0.02 and quantisation (0.002²/12) add in quadrature
    expected_std = np.sqrt(vehicle.acceleration_sensor.noise_rms ** 2 + 0.002 ** 2 / 12)
    assert np.mean(err) == pytest.approx(-0.3, abs=3e-4)
    assert np.std(err) == pytest.approx(expected_std, rel=0.01)
    assert np.std(noise[:, 0]) == pytest.approx(vehicle.deflection_sensor.noise_rms, rel=0.01)
    assert biased.deflection.read(0.0, 0.0)[0] == 100
    np.testing.assert_array_equal(noise, base.noise(100_000, seed=4))
    assert not np.array_equal(noise, base.noise(100_000, seed=5))


def test_full_scale_beyond_the_dbc_is_refused(vehicle):
    text = Path(vehicle.path).read_text().replace("full_scale_m_per_s2 = 40.0",
                                                  "full_scale_m_per_s2 = 80.0")
    wide = parse_vehicle(text, Path("wide.toml"))
    with pytest.raises(SensorError, match=r"\[sensors.body_acceleration\] full_scale: 80 exceeds "
                                          r"the range of SensorFrame.BodyAcc \(40\)"):
        SensorSet.from_vehicle(wide)


def test_unknown_signal_is_named(vehicle):
    sensor = type(vehicle.deflection_sensor)("Height", 0.1, 0.0)
    with pytest.raises(SensorError, match=r"\[sensors.x\] dbc_signal: SensorFrame has no signal "
                                          r"'Height'"):
        SensorModel.from_vehicle(sensor, "sensors.x")
