"""The back end in one call: design → discretise → check → realise → quantise → prove → compare.

:func:`run` is what the CLI, the golden writer and the tests share; it writes nothing.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from codegen.analysis import discretize as dz
from codegen.implement import realization
from codegen.implement.quantize import (
    QuantizationError,
    Quantized,
    best_realization,
    tables_to_controller,
)
from codegen.inputs import protocol
from codegen.inputs.vehicle import DEFAULT_VEHICLE, Vehicle, VehicleFileError, load_vehicle
from codegen.synthesis import design as synthesis
from codegen.synthesis.design import DesignResult
from codegen.verify import golden

CONTROLLERS = ("c1", "c2", "lqg")
HINF_QUANTIZED_REL_TOL = 0.01    # quantised loop's H∞ norm within 1 % of the float one


class InputError(ValueError):
    """Bad vehicle file, DBC or option (exit code 2); the message names the field or file."""


@dataclass(frozen=True)
class LoopCheck:
    """Discrete (exact ZOH plant, firmware timing) closed loop vs the continuous design."""

    spectral_radius: float
    hinf: float
    hinf_freq_rad_s: float
    hinf_continuous: float
    rms: tuple[float, ...]
    rms_continuous: tuple[float, ...]
    margins: dz.LoopMargins

    @property
    def margin(self) -> float:
        """Stability margin 1 − max|λ|."""
        return 1.0 - self.spectral_radius


@dataclass(frozen=True)
class Result:
    """Everything the back end computed (see the CLI for what is written where)."""

    vehicle: Vehicle
    protocol: protocol.Protocol
    design: DesignResult
    firmware_controller: str
    discrete: dict[str, dz.DiscreteController]
    plant: dz.DiscretePlant
    loops: dict[str, LoopCheck]
    quantized: Quantized
    candidates: dict[str, Quantized]
    quantized_loop: LoopCheck
    comparisons: dict[str, golden.Comparison]

    @property
    def promise_N(self) -> float:
        """Promised max |force_fixed − force_float| (N) for the same inputs and applied force."""
        return self.quantized.proof.error_bound_raw * self.protocol.force_scale


def check_loop(dp: dz.DiscretePlant, dc: dz.DiscreteController, plant, ctrl) -> LoopCheck:
    """Discrete loop poles, H∞ and RMS next to the continuous design's; refuses an unstable one."""
    cl = dz.discrete_closed_loop(dp, dc)
    rho = dz.spectral_radius(cl)
    if rho >= 1 - dz.STABILITY_MARGIN_MIN:
        raise dz.DiscretizationError(f"{dc.name}: discrete closed loop unstable, max |λ| = "
                                     f"{rho:.9f}")
    hinf, freq = dz.hinf_norm(cl)
    hinf_c = np.nan
    rms_c = (np.nan,) * cl.C.shape[0]
    if ctrl is not None:
        cc = dz.continuous_closed_loop(plant, ctrl)
        hinf_c = dz.hinf_norm(cc)[0]
        rms_c = tuple(float(v) for v in dz.rms_per_output(cc))
    return LoopCheck(rho, hinf, freq, float(hinf_c),
                     tuple(float(v) for v in dz.rms_per_output(cl)), rms_c, dz.loop_margins(dp, dc))


def run(vehicle_path: str | Path | None = None, dbc_path: str | Path | None = None,
        firmware_controller: str = "c1", progress: Callable[[str], None] | None = print,
        design_all: Callable[..., DesignResult] | None = None) -> Result:
    """Run the back end; bad input raises :class:`InputError` before anything is solved.

    ``design_all`` defaults to :func:`codegen.synthesis.design.design_all` (tests may pass another
    design).
    """
    say = progress or (lambda _msg: None)
    if firmware_controller not in CONTROLLERS:
        raise InputError(f"--controller: must be one of {CONTROLLERS}, got {firmware_controller!r}")
    try:
        vehicle = load_vehicle(vehicle_path or DEFAULT_VEHICLE)
        proto = protocol.load_protocol(vehicle, dbc_path or protocol.DEFAULT_DBC)
    except (VehicleFileError, protocol.ProtocolError) as exc:
        raise InputError(str(exc)) from exc
    say(f"design: {vehicle.path.name}")
    design = (design_all or synthesis.design_all)(vehicle, say)
    plant = design.plant
    dp = design.sampled_plant
    discrete, loops = {}, {}
    for name in CONTROLLERS:
        ctrl = design.controllers[name]
        discrete[name] = dz.controller_to_firmware(ctrl, plant.Dyu, vehicle.dt)
        loops[name] = check_loop(dp, discrete[name], plant, ctrl)
        say(f"discrete {name}: max|λ| {loops[name].spectral_radius:.6f}, H∞ "
            f"{loops[name].hinf:.4f} (continuous {loops[name].hinf_continuous:.4f})")

    chosen = discrete[firmware_controller]
    input_range = np.array([proto.input_limit_raw * s for s in proto.input_scale])
    cands = realization.candidates(chosen, input_range, vehicle.f_max)
    try:
        best, done = best_realization(cands, proto.input_scale, proto.force_scale,
                                      proto.force_limit_raw, proto.input_limit_raw)
    except QuantizationError as exc:
        raise QuantizationError(f"{firmware_controller}: {exc}") from exc
    qloop = check_loop(dp, tables_to_controller(best.tables, vehicle.dt, firmware_controller),
                       plant, None)
    rel = abs(qloop.hinf - loops[firmware_controller].hinf) / loops[firmware_controller].hinf
    if rel > HINF_QUANTIZED_REL_TOL:
        raise QuantizationError(f"{firmware_controller}: quantised loop H∞ {qloop.hinf:.6g} is "
                                f"{100 * rel:.3f} % from the float "
                                f"{loops[firmware_controller].hinf:.6g}")
    say(f"quantised {firmware_controller} ({best.realization}): max|λ| "
        f"{qloop.spectral_radius:.6f}, promise |fixed − float| ≤ "
        f"{best.proof.error_bound_raw * proto.force_scale:.4f} N")
    seqs = golden.sequences(dp, chosen, proto.input_scale, vehicle.f_max)
    comps = {n: golden.compare(n, best.tables, best.float_raw, s) for n, s in seqs.items()}
    promise = best.proof.error_bound_raw * proto.force_scale
    for comp in comps.values():
        if comp.max_error_N > promise:
            raise QuantizationError(f"{comp.name}: measured |fixed − float| {comp.max_error_N:.4g}"
                                    f" N exceeds the proven bound {promise:.4g} N")
    return Result(vehicle, proto, design, firmware_controller, discrete, dp, loops, best, done,
                  qloop, comps)
