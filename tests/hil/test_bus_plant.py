"""The firmware over SocketCAN on a car that is not the design's (in the VM under `make test-hil`).

A short lock-step run of class-b-30 on a heavier car (+60 kg) with a 30 Hz actuator and one sample
of transport delay: nothing lost, no E2E error, the plant's delay seen in the applied force, and
the RMS body acceleration within 1 % of the float design run on the same car, road and noise.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pytest

from hil.can.link import firmware_link
from hil.sim import scenarios
from hil.sim.car import CarOptions, bench_plant
from hil.sim.controllers import DEFAULT_DESIGN, DesignError, load_design
from hil.sim.run import run_scenario

DURATION_S = 1.0
RESULTS = Path(__file__).resolve().parents[2] / "build" / "hil" / "tests" / "plant"


@pytest.mark.bus
def test_firmware_on_a_heavier_car_with_actuator_lag_and_delay(vehicle, can_iface, ecu_binary):
    try:
        design = load_design(vehicle, os.environ.get("HIL_DESIGN", DEFAULT_DESIGN))
    except DesignError as exc:
        pytest.fail(f"{exc}")
    plant = bench_plant(vehicle, CarOptions(payload_kg=60.0, bandwidth_hz=30.0, delay_samples=1))
    scenario = scenarios.build("class-b-30", vehicle)
    RESULTS.mkdir(parents=True, exist_ok=True)
    with firmware_link(can_iface, log_path=RESULTS / "bus.log", period_s=vehicle.dt,
                       binary=ecu_binary) as link:
        result = run_scenario(scenario, link, vehicle, out_dir=RESULTS, duration=DURATION_S,
                              seed=2, reference=design.link("float"), plots=False, plant=plant)
    n = round(DURATION_S / vehicle.dt)
    frames = result["frames"]
    assert (frames["sent"], frames["received"], frames["lost"], frames["e2e_errors"]) == \
        (n, n, 0, 0)
    assert result["plant"]["ms_kg"] == pytest.approx(vehicle.ms + 60.0)
    assert result["rms"]["force"] > 10.0
    assert result["reference"]["rel_err"] <= 0.01, result["reference"]
    with np.load(RESULTS / "trace.npz") as trace:
        assert trace["applied_force"][:2].tolist() == [0.0, 0.0]  # one sample delay, then lag
        assert np.abs(trace["applied_force"]).max() > 1.0
