"""One bench run: a scenario's road, the plant and sensors in closed loop with a controller link.

Timing (docs/architecture.md), for k = 0 .. N−1 and T the sample period::

    y_k   = sensors(x1(t_k), z̈s(t_k⁻) = acc_row·x(t_k) + u_{k−1}/ms)     (u_{−1} = 0)
    u_k   = link.step(y_k)                      held on [t_k, t_{k+1})
    x(t_{k+1}) = plant step with u_k and the road samples of the period

Recorded at t_k with u_k accepted (``hil.sim.plant.OUTPUTS``): body_acc = z̈s with the force then
acting, susp_defl = x1, tire_defl = x3, tire_load = static load − tyre contact force (kt x3 for the
linear plant), force = u_k (the command), applied_force, tire_force (contact), stop_force. With the
ideal actuator of the design model the applied force is u_k and z̈s = acc_row·x + u_k/ms. The plant
(``hil.sim.plant.PlantSpec``) may differ from the design's car. The float reference design runs in
its own closed loop on the same plant, road samples and sensor-noise samples, so its difference
from the run under test is that controller's arithmetic and transport alone.
"""

from __future__ import annotations

import io
import json
import math
import sys
from collections.abc import Callable
from dataclasses import dataclass, fields
from pathlib import Path

import numpy as np

from codegen.files import write_bytes_atomic, write_json
from codegen.inputs.vehicle import Vehicle
from hil.sim import metrics
from hil.sim.controllers import ControllerLink
from hil.sim.plant import PlantSpec
from hil.sim.scenarios import Scenario
from hil.sim.sensors import SensorSet

OUTPUT_FILES = ("metrics.json", "time.png", "psd.png", "trace.npz")
Progress = Callable[[int, int], None]


class RunError(ValueError):
    """Run settings that cannot be simulated; the message names the option."""


@dataclass
class Trace:
    """Sampled signals of one closed loop (SI units), each of length N."""

    body_acc: np.ndarray
    susp_defl: np.ndarray
    tire_defl: np.ndarray
    tire_load: np.ndarray
    force: np.ndarray
    defl_reading: np.ndarray
    acc_reading: np.ndarray
    applied_force: np.ndarray
    tire_force: np.ndarray
    stop_force: np.ndarray

    def signals(self) -> dict[str, np.ndarray]:
        return {k: getattr(self, k) for k in metrics.SIGNALS}


class _Loop:
    """A plant, its sensors' readings and one controller link."""

    def __init__(self, plant: PlantSpec, link: ControllerLink, sensors: SensorSet, n: int,
                 substeps: int, scenario: Scenario) -> None:
        self.plant = plant.build(substeps, scenario.load)
        self.link = link
        self.sensors = sensors
        self.rec = np.zeros((len(fields(Trace)), n))

    def step(self, k: int, noise: np.ndarray, road: np.ndarray) -> None:
        x = self.plant.x
        _, defl = self.sensors.deflection.read(float(x[0]), float(noise[0]))
        _, acc = self.sensors.acceleration.read(self.plant.sensed_acc(), float(noise[1]))
        u = float(self.link.step(defl, acc))
        if not math.isfinite(u):
            raise ArithmeticError(f"controller {self.link.name}: non-finite force at step {k}")
        out = self.plant.outputs(u)
        self.rec[:, k] = (*out[:4], u, defl, acc, *out[4:])
        self.plant.advance(u, road)

    def trace(self) -> Trace:
        return Trace(*self.rec)


def sample_count(duration: float, dt: float) -> int:
    """Sample periods in ``duration`` (nearest whole number); RunError unless at least one."""
    if not (math.isfinite(duration) and duration > 0):
        raise RunError(f"--duration: must be > 0 s, got {duration!r}")
    n = int(round(duration / dt))
    if n < 1:
        raise RunError(f"--duration: {duration!r} s is shorter than one sample period ({dt} s)")
    return n


def simulate(scenario: Scenario, vehicle: Vehicle, links: list[ControllerLink], *,
             duration: float, seed: int, sensors: SensorSet, substeps: int = 1,
             progress: Progress | None = None, plant: PlantSpec | None = None
             ) -> tuple[np.ndarray, np.ndarray, list[Trace]]:
    """Run every link in its own closed loop on one road and one noise sequence.

    ``plant`` is the car on the bench (default: the design's ``vehicle``, linear, ideal actuator).

    Returns
    -------
    t : (N,) ndarray
        Sample instants t_k = k T (s).
    zr : (N,) ndarray
        Road height at t_k (m).
    traces : list of Trace
        One per link, in order.
    """
    dt = vehicle.dt
    n = sample_count(duration, dt)
    fine_t = np.arange(n * substeps + 1) * (dt / substeps)
    road = scenario.road.sample(fine_t, seed)
    noise = sensors.noise(n, seed)
    plant = plant or PlantSpec(vehicle)
    loops = [_Loop(plant, link, sensors, n, substeps, scenario) for link in links]
    report_every = max(1, n // 100)
    for k in range(n):
        period_road = road[k * substeps:(k + 1) * substeps + 1]
        for loop in loops:
            loop.step(k, noise[k], period_road)
        if progress is not None and (k % report_every == 0 or k == n - 1):
            progress(k + 1, n)
    return fine_t[:-1:substeps], road[:-1:substeps], [loop.trace() for loop in loops]


def progress_bar(label: str, stream=sys.stderr) -> Progress:
    """A one-line text progress bar on ``stream`` (redrawn in place)."""
    def show(done: int, total: int) -> None:
        width = 30
        filled = width * done // total
        stream.write(f"\r{label} [{'#' * filled}{'.' * (width - filled)}] "
                     f"{100 * done // total:3d}%")
        if done == total:
            stream.write("\n")
        stream.flush()
    return show


def run_scenario(scenario: Scenario, link: ControllerLink, vehicle: Vehicle, *,
                 out_dir: str | Path, duration: float | None = None, seed: int = 0,
                 reference: ControllerLink | None = None, sensors: SensorSet | None = None,
                 substeps: int = 1, plots: bool = True,
                 progress: Progress | None = None, plant: PlantSpec | None = None) -> dict:
    """Run ``scenario`` with ``link`` beside the float ``reference``; write and return the metrics.

    Parameters
    ----------
    scenario : Scenario
        From :func:`hil.sim.scenarios.build`.
    link : ControllerLink
        The controller under test (not closed here: the caller owns it).
    vehicle : Vehicle
        Plant parameters and sensor settings.
    out_dir : path
        Receives metrics.json, trace.npz and (``plots``, :func:`add_plots`) time.png, psd.png.
        Old copies are removed first, and each file is written whole, so a failed run leaves none
        of them behind.
    duration : float, optional
        Seconds of simulated time (default: the scenario's).
    seed : int
        Seeds the road and the sensor noise.
    reference : ControllerLink, optional
        The float design run in lock-step; ``None`` when ``link`` is that design itself (then its
        relative error is 0 by construction) or when no design is available (reference omitted).
    sensors : SensorSet, optional
        Default: from the vehicle file, no bias.
    plant : PlantSpec, optional
        The car on the bench (default: ``vehicle``'s, linear, ideal actuator); the limits judged
        are that car's.

    Returns
    -------
    dict
        The metrics.json content.
    """
    duration = scenario.duration if duration is None else duration
    sample_count(duration, vehicle.dt)  # bad settings fail before anything is touched
    if scenario.load is not None and (why := scenario.load.too_short(duration)):
        raise RunError(f"--duration: {why}")
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    for name in OUTPUT_FILES:
        (out_dir / name).unlink(missing_ok=True)
    sensors = sensors or SensorSet.from_vehicle(vehicle)
    plant = plant or PlantSpec(vehicle)
    car = plant.vehicle
    links = [link] if reference is None else [link, reference]
    t, zr, traces = simulate(scenario, vehicle, links, duration=duration, seed=seed,
                             sensors=sensors, substeps=substeps, progress=progress, plant=plant)
    main = traces[0]
    rms_values, peak_values = metrics.summary(main.signals())
    frames = dict(link.frames())
    # A bus link may report its last EcuStatus among the frame counts; it gets its own key.
    ecu_status = frames.pop("ecu_status", None) or getattr(link, "ecu_status", lambda: None)()
    result = {
        "scenario": scenario.name,
        "controller": link.name,
        "duration_s": t.size * vehicle.dt,
        "dt_s": vehicle.dt,
        "rms": rms_values,
        "peak": peak_values,
        "constraints": metrics.constraints(rms_values, peak_values, car, scenario.judge),
        "events": metrics.events(vars(main), vehicle.dt, car.s_max),
        "frames": frames,
        "reference": None,
        "timing": link.timing(),
        "ecu_status": ecu_status,
        "title": scenario.title,
        "seed": seed,
        "substeps": substeps,
        "vehicle": {"file": str(vehicle.path), "sha256": vehicle.sha256},
        "road": scenario.road.describe(),
        "sensors": sensors.describe(),
        "limits": {"susp_defl": car.s_max, "tire_load": car.static_load, "force": car.f_max},
        "plant": plant.describe(),
    }
    if scenario.load is not None:
        result["load"] = scenario.load.describe()
        result["ride_height"] = metrics.ride_height(t, main.susp_defl, scenario.load, car)
    ref_trace = main if link.name == "float" and reference is None else None
    if reference is not None:
        ref_trace = traces[1]
    if ref_trace is not None:
        ref_rms = metrics.rms(ref_trace.body_acc)
        rel = metrics.relative_error(rms_values["body_acc"], ref_rms)
        result["reference"] = {"controller": "float", "rms_body_acc": ref_rms,
                               "rel_err": rel if math.isfinite(rel) else None,
                               "rms": metrics.summary(ref_trace.signals())[0]}
    arrays = {"t": t, "zr": zr, **vars(main)}
    if ref_trace is not None:
        arrays.update({f"ref_{k}": v for k, v in vars(ref_trace).items()})
    write_bytes_atomic(out_dir / "trace.npz", _npz_bytes(arrays))
    _write_metrics(out_dir, result)
    return add_plots(out_dir, vehicle) if plots else result


def _write_metrics(out_dir: Path, result: dict) -> None:
    write_json(out_dir / "metrics.json", result, indent=2, allow_nan=False)


def add_plots(out_dir: str | Path, vehicle: Vehicle) -> dict:
    """Draw time.png and psd.png from a finished run's trace.npz; list them in its metrics.json.

    A run made inside the VM is plotted here on the host afterwards, where matplotlib is fast.
    Returns the updated metrics.
    """
    from hil.sim.plots import write_plots  # matplotlib only when plotting

    out_dir = Path(out_dir)
    result = json.loads((out_dir / "metrics.json").read_text(encoding="utf-8"))
    names = [f.name for f in fields(Trace)]
    with np.load(out_dir / "trace.npz") as npz:
        arrays = dict(npz)
    run = Trace(*(arrays[k] for k in names))
    ref = Trace(*(arrays[f"ref_{k}"] for k in names)) if f"ref_{names[0]}" in arrays else None
    paths = write_plots(out_dir, arrays["t"], arrays["zr"], run, ref, vehicle, result["title"],
                        result["controller"], result.get("limits"))
    result["plots"] = [str(p) for p in paths]
    _write_metrics(out_dir, result)
    return result


def _npz_bytes(arrays: dict[str, np.ndarray]) -> bytes:
    buf = io.BytesIO()
    np.savez_compressed(buf, **arrays)
    return buf.getvalue()
