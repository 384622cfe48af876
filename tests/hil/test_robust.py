"""``python -m hil robust`` on a tiny box, in-process: the loop matrix against the bench's own
loop, instability flagged rather than raised, the summary, the plot and the bus hand-off."""

from __future__ import annotations

import contextlib
import json

import numpy as np
import pytest
from conftest import fixture_design

from codegen.inputs.vehicle import Actuator, parse_vehicle
from hil import cli
from hil.sim import robust, scenarios
from hil.sim.controllers import StateSpaceLink, load_design
from hil.sim.plant import PlantSpec

TINY_BOX = """
[uncertainty]
sprung_mass_kg = [270.0, 330.0]
spring_law = "coil"
spring_rate_tolerance = 0.05
interior_points = 1

[actuator]
bandwidth_hz = 30.0
delay_samples = 1
"""


@pytest.fixture(scope="module")
def tiny(vehicle, tmp_path_factory):
    """The paper car with a 2 x 2 box and one interior point, its design.json beside it."""
    text = vehicle.path.read_text()
    start = text.index("[uncertainty]")
    end = text.index("[requirements]")
    text = text[:start] + TINY_BOX.lstrip() + "\n" + text[end:]
    folder = tmp_path_factory.mktemp("tiny")
    path = folder / "tiny.toml"
    path.write_text(text)
    car = parse_vehicle(text, path)
    design = folder / "design.json"
    design.write_text(json.dumps(fixture_design(car)))
    return car, design


def bench_loop(spec: PlantSpec, link: StateSpaceLink, s0: np.ndarray, n: int) -> np.ndarray:
    """The bench's plant and link stepped directly (no sensors): the states after each period,
    in the layout of robust.loop_matrix."""
    plant = spec.build()
    lag, d = plant.lag, spec.actuator.delay_samples
    n_p = plant.z.size
    plant.z = s0[:n_p].copy()
    i = n_p
    if not lag:
        plant.acting = float(s0[i])
        i += 1
    plant.act.fifo.clear()
    plant.act.fifo.extend(float(v) for v in s0[i:i + d])
    link.x = s0[i + d:].copy()
    out = []
    for _ in range(n):
        u = link.step(float(plant.x[0]), plant.sensed_acc())
        plant.advance(u, np.zeros(2))
        parts = [plant.z, *([] if lag else [[plant.acting]]), list(plant.act.fifo), link.x]
        out.append(np.concatenate(parts))
    return np.array(out)


@pytest.mark.parametrize("actuator", [Actuator(), Actuator(bandwidth_hz=20.0, delay_samples=2),
                                      Actuator(delay_samples=3)])
def test_loop_matrix_is_the_bench_loop(vehicle, design, actuator):
    spec = PlantSpec(vehicle, actuator=actuator)
    ref = design.link("float")
    link = StateSpaceLink("t", ref.a, ref.b, ref.c, ref.d, ref.e, 1e12)  # no clamp
    m = robust.loop_matrix(spec, link)
    rng = np.random.default_rng(3)
    s0 = rng.normal(size=m.shape[0]) * 1e-2
    got = bench_loop(spec, link, s0, 50)
    want = [s0]
    for _ in range(50):
        want.append(m @ want[-1])
    np.testing.assert_allclose(got, np.array(want[1:]), rtol=1e-9, atol=1e-12)


def test_unstable_controller_is_flagged_not_raised(vehicle, tmp_path):
    """Positive feedback of the body velocity estimate: ρ > 1 and the run diverges; the summary
    records both and nothing is raised."""
    doc = fixture_design(vehicle)
    doc["controllers"]["c2"]["C"] = [[+40000.0]]  # anti-sky-hook
    doc["controllers"]["c2"]["A"] = [[3.0]]       # and an estimator that overflows in 1 s
    path = tmp_path / "design.json"
    path.write_text(json.dumps(doc))
    design = load_design(vehicle, path)
    car = robust.cars(vehicle, actuator=Actuator(), interior_points=0)[0]
    entry = robust.run_car(car, vehicle, design, [scenarios.build("class-b-30", vehicle)],
                           controllers=("c2", "passive"), duration=1.0, seed=0)
    c2 = entry["controllers"]["c2"]
    assert c2["spectral_radius"] > 1.0 and not c2["stable"]
    run = c2["scenarios"]["class-b-30"]
    assert run["diverged"] and not run["finite"] and "state non-finite" in run["reason"]
    assert entry["controllers"]["passive"]["stable"]


def test_cars_and_bus_subset(tiny):
    car, _ = tiny
    all_cars = robust.cars(car)
    assert [c.kind for c in all_cars] == ["nominal"] + ["vertex"] * 4 + ["interior"]
    assert {(c.variant.ms, round(c.variant.ks)) for c in all_cars[1:5]} == {
        (m, round(car.ks * s)) for m in (270.0, 330.0) for s in (0.95, 1.05)}
    assert all(c.plant.actuator == car.actuator for c in all_cars)
    corners = robust.bus_variants(car, "corners", all_cars)
    assert [c.variant.name for c in corners] == [
        "nominal", "ms 270 kg, ks -1", "ms 270 kg, ks +1", "ms 330 kg, ks -1", "ms 330 kg, ks +1"]
    assert len(robust.bus_variants(car, "vertices", all_cars)) == 4
    assert robust.bus_variants(car, "none", all_cars) == []
    with pytest.raises(ValueError, match="--bus-variants"):
        robust.bus_variants(car, "some", all_cars)


def test_robust_command_on_a_tiny_box(tiny, tmp_path, capsys, monkeypatch):
    """Every car in-process, the firmware's place taken by the fixed-point link through the same
    bus code path (one run on the nominal car), summary and plot written."""
    car, design_path = tiny
    design = load_design(car, design_path)

    def fake_bus(args, needs_bus, argv):
        return "fake0", None

    @contextlib.contextmanager
    def fake_firmware_link(iface, **kwargs):
        link = design.link("fixed")
        link.name = "firmware"
        yield link

    monkeypatch.setattr(cli, "_resolve_bus", fake_bus)
    monkeypatch.setattr(cli.can_link, "firmware_link", fake_firmware_link)
    out = tmp_path / "robust"
    code = cli.main(["robust", "--vehicle", str(car.path), "--design", str(design_path),
                     "--duration", "1", "--bus-duration", "0.5", "--bus-variants", "nominal",
                     "--out", str(out)])
    printed = capsys.readouterr()
    assert code == 0, printed.err
    doc = json.loads((out / "summary.json").read_text())
    assert (out / "robust.png").stat().st_size > 10_000
    assert len(doc["cars"]) == 6 and doc["scenarios"] == ["class-b-30", "bump"]
    for entry in doc["cars"]:
        assert set(entry["controllers"]) == {"float", "fixed", "c2", "passive"}
        for name, c in entry["controllers"].items():
            for sc, run in c["scenarios"].items():
                assert run["finite"], (entry["name"], name, sc)
                assert set(run["limit_ratios"]) == {"susp_defl", "tire_load", "force"}
                if name != "passive":
                    assert run["ratio_to_passive"] > 0
        fixed = entry["controllers"]["fixed"]["scenarios"]["class-b-30"]
        assert fixed["rel_err_vs_float"] < 0.01
        assert entry["static_load_N"] == pytest.approx((entry["params"]["ms_kg"] + car.mu)
                                                       * car.g)
    assert doc["verdict"]["passive"]["stable_everywhere"]
    [bus] = doc["bus"]["runs"]
    assert bus["name"] == "nominal" and bus["within_1pct"] and bus["rel_err"] < 0.01
    assert (out / "bus" / "00" / "metrics.json").is_file()
    assert "firmware over CAN" in printed.out and "nominal" in printed.out


@pytest.mark.parametrize("extra, named", [
    (["--scenarios", "class-b-30,moon"], "--scenarios: unknown ['moon']"),
    (["--controllers", "firmware"], "--controllers: unknown ['firmware']"),
    (["--bus-duration", "1e-6"], "--duration: 1e-06 s is shorter"),
])
def test_robust_bad_options_exit_2(tiny, tmp_path, capsys, extra, named):
    car, design_path = tiny
    code = cli.main(["robust", "--vehicle", str(car.path), "--design", str(design_path),
                     "--bus-variants", "none", "--out", str(tmp_path / "r"), *extra])
    assert code == 2 and named in capsys.readouterr().err
    assert not (tmp_path / "r").exists()


@pytest.mark.parametrize("wrong", [None, "table"])
def test_robust_runs_the_scheduled_firmware(tiny, tmp_path, capsys, monkeypatch, wrong):
    """With a schedule in design.json, robust's bus part also runs the firmware with
    ``--tables scheduled`` on payload-step (an ECU stand-in here, test_schedule_link.EcuOnBus)
    and records the verdict, the switch and the force steps; a wrong table is exit 3."""
    from test_schedule_link import EcuOnBus, NoLog, scheduled_design

    from codegen.inputs.protocol import load_database
    from hil.can.link import FirmwareLink

    car, _ = tiny
    design_path = tmp_path / "design.json"
    design_path.write_text(json.dumps(scheduled_design(car)))
    design = load_design(car, design_path)
    tables_asked = []

    @contextlib.contextmanager
    def fake_firmware_link(iface, *, ecu_tables="one", **kwargs):
        tables_asked.append(ecu_tables)
        if ecu_tables == "scheduled":
            db = load_database()
            yield FirmwareLink(EcuOnBus(design.link("scheduled"), db, wrong=wrong), iface,
                               NoLog(), db=db)
            return
        link = design.link("fixed")
        link.name = "firmware"
        yield link

    monkeypatch.setattr(cli, "_resolve_bus", lambda args, needs_bus, argv: ("fake0", None))
    monkeypatch.setattr(cli.can_link, "firmware_link", fake_firmware_link)
    out = tmp_path / "robust"
    code = cli.main(["robust", "--vehicle", str(car.path), "--design", str(design_path),
                     "--controllers", "passive", "--scenarios", "bump", "--bus-duration", "0.2",
                     "--bus-variants", "nominal", "--no-plots", "--out", str(out)])
    printed = capsys.readouterr()
    assert tables_asked == ["one", "scheduled"]
    sched = json.loads((out / "summary.json").read_text())["bus"]["scheduled"]
    assert sched["scenario"] == "payload-step" and sched["duration_s"] == pytest.approx(6.0)
    assert (out / "bus" / "scheduled" / "trace.npz").is_file()
    [switch] = sched["switches"]
    assert sched["switch_t_s"] == switch["t_s"] > scenarios.LOAD_AT_S
    assert sched["max_force_step_N"] == switch["max_force_step_N"] > 0
    assert sched["active_table_checked"] == 599
    assert "scheduled firmware over CAN, payload-step 6 s: bit-exact" in printed.out
    if wrong is None:
        assert code == 0 and sched["bit_exact"] and sched["max_abs_force_diff_N"] == 0.0
    else:
        assert code == cli.CHECK_FAILED and not sched["bit_exact"]
        assert sched["active_table_mismatches"] == 599
        assert "FAIL: the scheduled firmware on payload-step is not bit-exact" in printed.err
