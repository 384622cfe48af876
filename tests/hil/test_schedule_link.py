"""The bench's load-scheduled controller (``--controller scheduled``): the bit-exact schedule model
in-process, a payload step that switches tables, and the force around the switch."""

from __future__ import annotations

import json

import numpy as np
import pytest

from hil import cli
from hil.sim import scenarios
from hil.sim.controllers import DesignError, load_design
from hil.sim.run import run_scenario, schedule_switches
from tests.hil.conftest import fixture_design, skyhook

CROSSFADE_STEPS = 200


def scheduled_design(vehicle) -> dict:
    """The fixture design plus a two-table schedule: a soft and a stiff sky-hook, switching at
    +50 kg (up) and +30 kg (down) of estimated payload."""
    from codegen.analysis.discretize import DiscreteController
    from codegen.implement.quantize import quantize

    doc = fixture_design(vehicle)
    tables = []
    for k_defl in (3000.0, 20000.0):
        c = skyhook(vehicle.dt, 2500.0, k_defl)
        dc = DiscreteController("c1", *(np.array(c[k], float) for k in "ABCDE"), vehicle.dt)
        tables.append(quantize(dc, (1e-5, 0.002), 0.1, 15000).tables.to_json())
    gain = 1 << 32
    doc["schedule"] = {"tables": tables, "defl_offset": [0, -3000],
                       "up_above": [50 << 16, (1 << 31) - 1],
                       "down_below": [-(1 << 31), 30 << 16],
                       "defl_gain": round(-vehicle.ks * 1e-5 / vehicle.g * gain),
                       "force_gain": round(0.1 / vehicle.g * gain), "initial": 0,
                       "filter_shift": 9, "dwell_steps": 100, "warmup_steps": 100,
                       "crossfade_steps": CROSSFADE_STEPS}
    return doc


@pytest.fixture
def sched_design_path(vehicle, tmp_path):
    path = tmp_path / "design.json"
    path.write_text(json.dumps(scheduled_design(vehicle)))
    return path


def test_payload_step_switches_without_a_force_jump(vehicle, sched_design_path, tmp_path):
    design = load_design(vehicle, sched_design_path)
    link = design.link("scheduled")
    result = run_scenario(scenarios.build("payload-step", vehicle), link, vehicle,
                          out_dir=tmp_path / "run", plots=False)
    sched = result["schedule"]
    assert sched["initial"] == 0 and sched["tables"] == [0, 1]
    [switch] = sched["switches"]
    assert (switch["from"], switch["to"]) == (0, 1)
    assert switch["t_s"] > scenarios.LOAD_AT_S
    trace = np.load(tmp_path / "run" / "trace.npz")
    assert trace["active_table"].shape == trace["t"].shape
    # the crossfade allows |u_b − u_a| / CROSSFADE_STEPS ≤ 2 Fmax / 200 = 15 N per period on top
    # of the force's own change; the road's change elsewhere is the yardstick for the latter
    allowed = sched["max_force_step_elsewhere_N"] + 2 * vehicle.f_max / CROSSFADE_STEPS
    assert switch["max_force_step_N"] <= allowed


def test_run_cli_prints_the_switch(sched_design_path, tmp_path, capsys):
    code = cli.main(["run", "--scenario", "payload-step", "--controller", "scheduled",
                     "--design", str(sched_design_path), "--out", str(tmp_path / "o"),
                     "--no-plots", "--no-reference"])
    out = capsys.readouterr().out
    assert code == 0 and "tables 0 -> 1 at" in out


def test_no_schedule_is_a_clear_error(vehicle, design):
    with pytest.raises(DesignError, match="schedule: missing"):
        design.link("scheduled")


def test_schedule_switches_report():
    t = np.arange(10) * 0.001
    force = np.array([0, 0, 1, 2, 3, 3, 3, 3, 3, 3], float)
    active = np.array([0, 0, 0, 0, 1, 1, 1, 1, 1, 1])
    doc = schedule_switches(t, force, active)
    assert doc["switches"] == [{"t_s": pytest.approx(0.004), "from": 0, "to": 1,
                                "max_force_step_N": 1.0}]
    assert doc["tables"] == [0, 1] and doc["max_force_step_elsewhere_N"] is None
