"""Speed of the bench's own side: ``python -m bench.sim --out build/bench/hil-sim.json``.

In a real-time firmware run the bench must, within one sample period T, step the plant, read the
sensors and step the float reference beside the bus exchange. This measures that work in-process
(the bus excluded) as mean microseconds per period over a class-b-30 run, and the simulation speed
as simulated seconds per wall-clock second. Goal: the bench's share at most 20 % of T.
"""

from __future__ import annotations

import argparse
import json
import platform
import sys
import time
from pathlib import Path

import numpy as np

from codegen.files import write_json
from codegen.inputs.vehicle import DEFAULT_VEHICLE, VehicleFileError, load_vehicle
from hil.sim import scenarios
from hil.sim.controllers import DEFAULT_DESIGN, DesignError, load_design
from hil.sim.plant import QuarterCar
from hil.sim.run import simulate
from hil.sim.sensors import SensorSet

BENCH_SHARE_GOAL = 0.2  # of the sample period, leaving the rest to the bus and the ECU


def _per_step_us(scenario, vehicle, links, seconds: float) -> float:
    start = time.perf_counter()
    simulate(scenario, vehicle, links, duration=seconds, seed=0,
             sensors=SensorSet.from_vehicle(vehicle))
    return (time.perf_counter() - start) / round(seconds / vehicle.dt) * 1e6


def measure(vehicle, design, seconds: float = 10.0) -> dict:
    """Figures for build/bench/hil-sim.json (see the module docstring)."""
    scenario = scenarios.build("class-b-30", vehicle)
    car = QuarterCar(vehicle)
    road = np.zeros(2)
    n = 20_000
    start = time.perf_counter()
    for _ in range(n):
        car.advance(10.0, road)
    plant_us = (time.perf_counter() - start) / n * 1e6
    # A firmware run's in-process work: one plant + sensors for the run, one loop for the reference.
    reference_only_us = _per_step_us(scenario, vehicle, [design.link("float")], seconds)
    two_loops_us = _per_step_us(scenario, vehicle, [design.link("float"), design.link("float")],
                                seconds)
    fixed_us = _per_step_us(scenario, vehicle, [design.link("fixed")], seconds)
    period_us = vehicle.dt * 1e6
    bench_share = two_loops_us / period_us
    return {
        "machine": platform.machine(),
        "python": platform.python_version(),
        "sample_period_us": period_us,
        "plant_step_us": plant_us,
        "closed_loop_float_step_us": reference_only_us,
        "closed_loop_fixed_step_us": fixed_us,
        "realtime_run_bench_step_us": two_loops_us,
        "realtime_run_bench_share_of_period": bench_share,
        "goal_bench_share_max": BENCH_SHARE_GOAL,
        "goal_met": bench_share <= BENCH_SHARE_GOAL,
        "simulated_s_per_wall_s_float": period_us / reference_only_us,
        "measured_over_simulated_s": seconds,
    }


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m bench.sim", description=__doc__.split("\n")[0])
    p.add_argument("--vehicle", type=Path, default=DEFAULT_VEHICLE, metavar="FILE")
    p.add_argument("--design", type=Path, default=DEFAULT_DESIGN, metavar="FILE")
    p.add_argument("--out", type=Path, required=True, metavar="FILE")
    args = p.parse_args(argv)
    try:
        vehicle = load_vehicle(args.vehicle)
        figures = measure(vehicle, load_design(vehicle, args.design))
    except (VehicleFileError, DesignError) as exc:
        print(f"python -m bench.sim: error: {exc}", file=sys.stderr)
        return 2
    write_json(args.out, figures, indent=2)
    print(json.dumps(figures, indent=2))
    return 0 if figures["goal_met"] else 1


if __name__ == "__main__":
    sys.exit(main())
