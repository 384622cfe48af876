"""One bench run: a scenario's road, the plant and sensors in closed loop with a controller link.

Timing (docs/architecture.md), for k = 0 .. N−1 and T the sample period::

    y_k   = sensors(x1(t_k), z̈s(t_k⁻) = acc_row·x(t_k) + u_{k−1}/ms)     (u_{−1} = 0)
    u_k   = link.step(y_k)                      held on [t_k, t_{k+1})
    x(t_{k+1}) = plant step with u_k and the road samples of the period

Recorded at t_k with u_k acting: body_acc = acc_row·x + u_k/ms, susp_defl = x1, tire_defl = x3,
tire_load = kt x3, force = u_k. The float reference design runs in its own closed loop on the same
road samples and the same sensor-noise samples, so its difference from the run under test is that
controller's arithmetic and transport alone.
"""

from __future__ import annotations

import io
import json
import math
import os
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass, fields
from pathlib import Path

import numpy as np

from codegen.inputs.vehicle import Vehicle
from hil.sim import metrics
from hil.sim.controllers import ControllerLink
from hil.sim.plant import QuarterCar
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

    def signals(self) -> dict[str, np.ndarray]:
        return {k: getattr(self, k) for k in metrics.SIGNALS}


@dataclass(frozen=True)
class PeriodUpdate:
    """The plant over one controller period as one precomputed affine map.

    With the force held at u_k and the road a straight line between its sub-step samples, the m
    plant steps x ← Φ x + Γ_f u + Γ_r ż_r,j of a period compose to::

        x_{k+1} = Φᵐ x_k + (Σ_{j<m} Φʲ Γ_f) u_k + r_k,    r_k = Σ_{j<m} Φ^(m−1−j) Γ_r ż_r,k,j

    ``r`` (the road's part, which does not depend on the controller) is formed for every period
    at once before the loop, so the loop only does the 4 × 4 update with the force.
    """

    phi: tuple[tuple[float, ...], ...]   # Φᵐ, row by row
    gamma: tuple[float, ...]             # Σ Φʲ Γ_f
    road: list[tuple[float, ...]]        # r_k for every period k

    @classmethod
    def build(cls, plant: QuarterCar, road: np.ndarray, n: int) -> PeriodUpdate:
        m = plant.substeps
        slopes = np.diff(road[: n * m + 1]).reshape(n, m) / plant.h
        phi_t, gamma_f = np.eye(4), np.zeros(4)
        r = np.zeros((n, 4))
        for j in range(m):
            gamma_f = plant.phi @ gamma_f + plant.gamma[:, 0]
            phi_t = plant.phi @ phi_t
            r = r @ plant.phi.T + slopes[:, j:j + 1] * plant.gamma[:, 1]
        return cls(tuple(map(tuple, phi_t.tolist())), tuple(gamma_f.tolist()),
                   list(map(tuple, r.tolist())))


class _WholeStep:
    """begin_step/end_step of a link that has only step(): the force is there at once."""

    def __init__(self, link: ControllerLink) -> None:
        self._step = link.step
        self._force = 0.0

    def begin_step(self, susp_defl_m: float, body_acc_m_s2: float) -> None:
        self._force = self._step(susp_defl_m, body_acc_m_s2)

    def end_step(self) -> float:
        return self._force


def _closed_loop(link: ControllerLink, plant: QuarterCar, update: PeriodUpdate,
                 sensors: SensorSet, noise: list[tuple[float, float]],
                 progress: Progress | None) -> Trace:
    """One controller on the plant for every period of ``update``; the sampled signals.

    The per-period work is the link's step and the 4-state update in plain floats (numpy's call
    overhead dominates at this size); what follows from the recorded columns is formed after the
    loop, vectorised. A link with ``begin_step``/``end_step`` (the firmware over CAN) gets the
    sensor frame first, and the part of the update that needs no force, Φᵐ x_k + r_k, is done while
    the ECU computes.
    """
    n = len(update.road)
    (p00, p01, p02, p03), (p10, p11, p12, p13), (p20, p21, p22, p23), (p30, p31, p32, p33) = \
        update.phi
    g0, g1, g2, g3 = update.gamma
    a0, a1, a2, a3 = (float(v) for v in plant.acc_row)
    inv_ms = 1.0 / plant.vehicle.ms
    read_defl, read_acc = sensors.deflection.read, sensors.acceleration.read
    split = link if hasattr(link, "begin_step") and hasattr(link, "end_step") else _WholeStep(link)
    begin, end, name = split.begin_step, split.end_step, link.name
    x0, x1, x2, x3 = (float(v) for v in plant.x)
    u = 0.0
    rec = []
    record = rec.append
    report_every = max(1, n // 100)
    for k, ((r0, r1, r2, r3), (n_defl, n_acc)) in enumerate(zip(update.road, noise,
                                                                 strict=True)):
        acc_free = a0 * x0 + a1 * x1 + a2 * x2 + a3 * x3
        _, defl = read_defl(x0, n_defl)
        _, acc = read_acc(acc_free + u * inv_ms, n_acc)  # the force of the last period acts
        begin(defl, acc)
        record_x0, record_x2 = x0, x2
        x0, x1, x2, x3 = (p00 * x0 + p01 * x1 + p02 * x2 + p03 * x3 + r0,
                          p10 * x0 + p11 * x1 + p12 * x2 + p13 * x3 + r1,
                          p20 * x0 + p21 * x1 + p22 * x2 + p23 * x3 + r2,
                          p30 * x0 + p31 * x1 + p32 * x2 + p33 * x3 + r3)
        u = float(end())
        if not math.isfinite(u):
            raise ArithmeticError(f"controller {name}: non-finite force at step {k}")
        record((acc_free, record_x0, record_x2, u, defl, acc))
        x0, x1, x2, x3 = x0 + g0 * u, x1 + g1 * u, x2 + g2 * u, x3 + g3 * u
        if progress is not None and (k % report_every == 0 or k == n - 1):
            progress(k + 1, n)
    plant.x = np.array([x0, x1, x2, x3])
    acc_free, susp_defl, tire_defl, force, defl_reading, acc_reading = \
        np.array(rec, dtype=float).reshape(n, 6).T
    return Trace(body_acc=acc_free + force * inv_ms, susp_defl=susp_defl, tire_defl=tire_defl,
                 tire_load=plant.vehicle.kt * tire_defl, force=force, defl_reading=defl_reading,
                 acc_reading=acc_reading)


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
             progress: Progress | None = None) -> tuple[np.ndarray, np.ndarray, list[Trace]]:
    """Run every link in its own closed loop on one road and one noise sequence.

    Returns
    -------
    t : (N,) ndarray
        Sample instants t_k = k T (s).
    zr : (N,) ndarray
        Road height at t_k (m).
    traces : list of Trace
        One per link, in order.
    """
    t, zr, traces, _ = _simulate_timed(scenario, vehicle, links, duration=duration, seed=seed,
                                       sensors=sensors, substeps=substeps, progress=progress)
    return t, zr, traces


def _simulate_timed(scenario: Scenario, vehicle: Vehicle, links: list[ControllerLink], *,
                    duration: float, seed: int, sensors: SensorSet, substeps: int,
                    progress: Progress | None) -> tuple[np.ndarray, np.ndarray, list[Trace],
                                                        list[float]]:
    """:func:`simulate`, and the wall seconds of the set-up (road, noise, plant maps) and of
    each link's loop."""
    started = time.monotonic()
    dt = vehicle.dt
    n = sample_count(duration, dt)
    fine_t = np.arange(n * substeps + 1) * (dt / substeps)
    road = scenario.road.sample(fine_t, seed)
    noise = list(map(tuple, sensors.noise(n, seed).tolist()))
    update = PeriodUpdate.build(QuarterCar(vehicle, substeps), road, n)
    seconds = [time.monotonic() - started]
    # The loops do not interact: each runs whole, the first (the one under test) with progress.
    traces = []
    for i, link in enumerate(links):
        started = time.monotonic()
        traces.append(_closed_loop(link, QuarterCar(vehicle, substeps), update, sensors, noise,
                                   progress if i == 0 else None))
        seconds.append(time.monotonic() - started)
    return fine_t[:-1:substeps], road[:-1:substeps], traces, seconds


def progress_bar(label: str, stream=sys.stderr, clock: Callable[[], float] = time.monotonic
                 ) -> Progress:
    """A one-line text progress bar with the rate in steps/s on ``stream`` (redrawn in place)."""
    started = clock()

    def show(done: int, total: int) -> None:
        width = 30
        filled = width * done // total
        elapsed = clock() - started
        rate = done / elapsed if elapsed > 0 else 0.0
        eta = f"{(total - done) / rate:5.0f} s left" if rate > 0 and done < total else " " * 11
        stream.write(f"\r{label} [{'#' * filled}{'.' * (width - filled)}] "
                     f"{100 * done // total:3d}% {rate:7.0f} steps/s {eta}")
        if done == total:
            stream.write("\n")
        stream.flush()
    return show


def summary_line(result: dict) -> str:
    """One line on a finished run: steps, wall time and rate of its loop, frames, RMS acc."""
    wall, frames = result["wall"], result["frames"]
    bus = (f", {frames['sent']} frames sent, {frames['lost']} lost, {frames['e2e_errors']} E2E "
           "errors" if frames.get("sent") else "")
    return (f"{result['scenario']}/{result['controller']}: {wall['steps']} steps in "
            f"{wall['loop_s']:.1f} s ({wall['steps_per_s']:.0f} steps/s){bus}; RMS body acc "
            f"{result['rms']['body_acc']:.3f} m/s²")


def _write_atomic(path: Path, data: bytes) -> None:
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_bytes(data)
    os.replace(tmp, path)


def run_scenario(scenario: Scenario, link: ControllerLink, vehicle: Vehicle, *,
                 out_dir: str | Path, duration: float | None = None, seed: int = 0,
                 reference: ControllerLink | None = None, sensors: SensorSet | None = None,
                 substeps: int = 1, plots: bool = True,
                 progress: Progress | None = None) -> dict:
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

    Returns
    -------
    dict
        The metrics.json content.
    """
    duration = scenario.duration if duration is None else duration
    sample_count(duration, vehicle.dt)  # bad settings fail before anything is touched
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    for name in OUTPUT_FILES:
        (out_dir / name).unlink(missing_ok=True)
    sensors = sensors or SensorSet.from_vehicle(vehicle)
    links = [link] if reference is None else [link, reference]
    t, zr, traces, seconds = _simulate_timed(scenario, vehicle, links, duration=duration,
                                             seed=seed, sensors=sensors, substeps=substeps,
                                             progress=progress)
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
        "constraints": metrics.constraints(rms_values, peak_values, vehicle, scenario.judge),
        "frames": frames,
        "reference": None,
        "timing": link.timing(),
        # The bench's speed, not a result of the run: wall seconds of the set-up before the
        # loops and of the loop under test (``steps_per_s`` is its rate).
        "wall": {"steps": int(t.size), "setup_s": seconds[0], "loop_s": seconds[1],
                 "steps_per_s": t.size / seconds[1]},
        "ecu_status": ecu_status,
        "title": scenario.title,
        "seed": seed,
        "substeps": substeps,
        "vehicle": {"file": str(vehicle.path), "sha256": vehicle.sha256},
        "road": scenario.road.describe(),
        "sensors": sensors.describe(),
        "limits": {"susp_defl": vehicle.s_max, "tire_load": vehicle.static_load,
                   "force": vehicle.f_max},
    }
    ref_trace = main if link.name == "float" and reference is None else None
    if reference is not None:
        ref_trace = traces[1]
    arrays = {"t": t, "zr": zr, **vars(main)}
    if ref_trace is not None:
        _attach_reference(result, arrays, ref_trace)
    _write_atomic(out_dir / "trace.npz", _npz_bytes(arrays))
    _write_metrics(out_dir, result)
    return add_plots(out_dir, vehicle) if plots else result


def _attach_reference(result: dict, arrays: dict, ref_trace: Trace) -> None:
    """The float design's run into the metrics (``reference``) and the arrays (``ref_*``)."""
    ref_rms = metrics.rms(ref_trace.body_acc)
    rel = metrics.relative_error(result["rms"]["body_acc"], ref_rms)
    result["reference"] = {"controller": "float", "rms_body_acc": ref_rms,
                           "rel_err": rel if math.isfinite(rel) else None,
                           "rms": metrics.summary(ref_trace.signals())[0]}
    arrays.update({f"ref_{k}": v for k, v in vars(ref_trace).items()})


def add_reference(out_dir: str | Path, scenario: Scenario, vehicle: Vehicle,
                  reference: ControllerLink, sensors: SensorSet) -> dict:
    """Run the float ``reference`` on a finished run's road and noise; add it to its results.

    A run over the bus in the VM leaves the reference, which needs no bus, to the host: the same
    scenario, seed, sub-steps and sensors give the same road and noise samples here. Returns the
    updated metrics.
    """
    out_dir = Path(out_dir)
    result = json.loads((out_dir / "metrics.json").read_text(encoding="utf-8"))
    if result["scenario"] != scenario.name or result["sensors"] != sensors.describe():
        raise RunError(f"{out_dir}: the run was made with another scenario or other sensors "
                       "than its reference would be")
    _, _, [ref_trace] = simulate(scenario, vehicle, [reference], duration=result["duration_s"],
                                 seed=result["seed"], sensors=sensors,
                                 substeps=result["substeps"])
    with np.load(out_dir / "trace.npz") as npz:
        arrays = dict(npz)
    _attach_reference(result, arrays, ref_trace)
    _write_atomic(out_dir / "trace.npz", _npz_bytes(arrays))
    _write_metrics(out_dir, result)
    return result


def _write_metrics(out_dir: Path, result: dict) -> None:
    _write_atomic(out_dir / "metrics.json",
                  (json.dumps(result, indent=2, allow_nan=False) + "\n").encode())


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
                        result["controller"])
    result["plots"] = [str(p) for p in paths]
    _write_metrics(out_dir, result)
    return result


def _npz_bytes(arrays: dict[str, np.ndarray]) -> bytes:
    buf = io.BytesIO()
    np.savez_compressed(buf, **arrays)
    return buf.getvalue()
