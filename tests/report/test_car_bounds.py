"""No design goes below the lower bound of its own car (docs/results.md Section 5).

Two independent computations meet here: the designs' RMS body acceleration on each car of the
box as codegen's robustness check computed it (build/codegen/robustness.json: the car with its
actuator and delay, the controller, Lyapunov), and the Lagrange-dual bound of
``report.tradeoff.car_bounds`` (the bare car, LQG at the dual multipliers). A design that meets
every random-road limit on a car can only be above that car's bound; this fails if either side
is wrong.
"""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from codegen.analysis.closed_loop import limits
from codegen.inputs.vehicle import load_vehicle
from codegen.model.quarter_car import quarter_car
from codegen.model.variants import box
from report import tradeoff

ROBUSTNESS = Path(__file__).resolve().parents[2] / "build" / "codegen" / "robustness.json"
# nominal, the lightest and the heaviest corners (with the slow actuator), two interior points
CARS = ("nominal", "ms 180 kg, ks -1, cs -1, kt +1, mu +1, act 12 Hz",
        "ms 180 kg, ks +1, cs +1, kt -1, mu -1, act 12 Hz",
        "ms 420 kg, ks -1, cs +1, kt +1, mu -1, act 100 Hz")
INTERIOR = 2


@pytest.fixture(scope="module")
def robustness():
    if not ROBUSTNESS.exists():
        pytest.fail(f"{ROBUSTNESS} missing: run `make design-json` first (make test-report does)")
    return json.loads(ROBUSTNESS.read_text())


def test_no_design_beats_its_cars_bound(robustness):
    v = load_vehicle()
    variants = {x.name: x for x in box(v)}
    interior = [n for n in variants if n.startswith("ms ") and "." in n][:INTERIOR]
    assert set(CARS) <= set(variants) and len(interior) == INTERIOR
    multiple = v.design["rms_multiple"]
    checked = 0
    for name in (*CARS, *interior):
        car = variants[name].vehicle(v)
        bound = tradeoff.dual_bound(quarter_car(car, car.design_class, car.design_speed),
                                    multiple).rms_body_acc
        for design, doc in robustness["designs"].items():
            row = next(r for r in doc["cars"] if r["car"] == name)
            if "rms" not in row:
                continue                       # refused before its RMS was computed
            ratios = [r for k, r in row["limit_ratios"].items() if k.startswith("rms:")]
            if max(ratios) > 1.0:
                continue                       # breaks a limit there: the bound says nothing
            assert row["rms"]["body_acc_m_s2"] >= bound * (1 - 1e-9), (design, name, bound)
            checked += 1
    assert checked >= 3 * len(CARS)           # the designs meet the limits on these cars


def test_car_bounds_match_the_nominal_bound_and_fall_with_load():
    v = load_vehicle()
    per_car = tradeoff.car_bounds(v, v.design["rms_multiple"])
    nominal = tradeoff.dual_bound(quarter_car(v, v.design_class, v.design_speed),
                                  v.design["rms_multiple"])
    assert per_car[0].car == "nominal"
    assert per_car[0].bound.rms_body_acc == pytest.approx(nominal.rms_body_acc, rel=1e-9)
    multiple, cars = v.design["rms_multiple"], {x.name: x.vehicle(v) for x in box(v)}
    for cb in per_car:
        lim = limits(cars[cb.car])
        if all(multiple * cb.passive_rms[q] <= lim[q] for q in lim):   # passive is a candidate
            assert 0 < cb.bound.rms_body_acc <= cb.passive_rms["body_acc_m_s2"], cb.car
    # a cap on the tyre load relative to passive can only raise each car's bound
    capped = tradeoff.car_bounds(v, v.design["rms_multiple"], 1.0)
    for a, b in zip(per_car, capped, strict=True):
        assert b.bound.rms_body_acc >= a.bound.rms_body_acc * (1 - 1e-9), a.car
