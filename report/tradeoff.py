"""The comfort / road-holding / stroke trade-off and the lower bound every design is held to.

Lower bound (weak duality). For the linear plant of ``codegen.model.quarter_car`` (road, sensors
and their noise as the design sees them) and any causal controller K, let J_0(K) = E[z̈s²] and
J_i(K) = E[z2_i²] (stroke, tyre load, force, normalised by their limits). For every λ ≥ 0 and every
K meeting the random-road limits J_i(K) ≤ c_i = (s_i / m)² (m = rms_multiple, s_i a limit scale)::

    J_0(K) ≥ J_0(K) + Σ λ_i (J_i(K) − c_i) ≥ min_K' [J_0 + Σ λ_i J_i](K') − Σ λ_i c_i = g(λ)

The inner minimum is the LQG problem with weights √λ_i: by the separation theorem its optimum over
all causal (even nonlinear) output feedbacks is the LQG controller, whose cost the exact
covariance gives. So √g(λ) is a lower bound on RMS z̈s for every controller that meets the
random-road limits on this model; the designs are held to those and more (bump peaks,
implementability, the uncertainty box), so none can go below it. ``codegen.synthesis.lqg``
maximises g over λ; here g is re-evaluated at that λ with the limits exactly as stated (the solver
tightens them slightly), which keeps the inequality rigorous.

Per car. The same bound on each car of the uncertainty box (``car_bounds``: that car's plant,
its own static load as the tyre-load limit) is what any controller — fixed, scheduled by payload
or otherwise — can at best reach on that car.

The Pareto fronts are the same bound with one limit swept (``limit_scale``): the least RMS body
acceleration any controller can reach at each tyre-load (or stroke) RMS. The weight search's own
family (H∞ central controllers over a grid of z2 weights at C1's γ back-off) is traced beside it.
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass

import numpy as np

from codegen.analysis.closed_loop import (
    closed_loop,
    lyapunov_rms,
    passive_controller,
    random_road_rms,
)
from codegen.inputs.vehicle import Vehicle
from codegen.model.quarter_car import Plant, quarter_car
from codegen.model.variants import box
from codegen.synthesis.hinf import Infeasible, SynthesisError, central_controller, gamma_optimal
from codegen.synthesis.lqg import lqg_bound
from codegen.synthesis.weights import WEIGHT_NAMES, weighted_plant

LIMITED = ("stroke_m", "tire_load_N", "force_N")
GRID_DECADES = (-2.0, -1.0, -0.5, 0.0, 0.5, 1.0)   # log10 of each z2 weight in the family sweep
# swept limit / file limit: tyre load from well below passive to past the limit; the stroke limit
# only binds well below the file's (the designs use about a third of it)
FRONT_SCALES = tuple(float(x) for x in np.geomspace(0.35, 1.6, 14))
STROKE_FRONT_SCALES = tuple(float(x) for x in np.geomspace(0.12, 1.0, 14))


# limit scales tried in turn for the multipliers (1: as stated)
RETRY_TIGHTENING = (1.0, 1.0 - 1e-4, 1.0 - 1e-3)


@dataclass(frozen=True)
class Bound:
    """√g(λ) (m/s²) at the multipliers λ, and the limit scales it was computed for."""

    rms_body_acc: float
    multipliers: dict[str, float]
    limit_scale: tuple[float, float, float]


def dual_bound(plant: Plant, rms_multiple: float,
               limit_scale: tuple[float, float, float] = (1.0, 1.0, 1.0)) -> Bound:
    """The lower bound √g(λ*) of the module docstring for the given limit scales.

    When the dual solver stops with its controller a hair over a limit (it then refuses), λ is
    taken from the same problem with the limits tightened by :data:`RETRY_TIGHTENING`: g is
    still evaluated with the limits as stated, so the bound stays rigorous, only a little less
    tight.

    Raises
    ------
    SynthesisError
        The dual solver failed (``codegen.synthesis.lqg.lqg_bound``) at every tightening.
    """
    for k, shrink in enumerate(RETRY_TIGHTENING):
        try:
            best = lqg_bound(plant, rms_multiple, "dual bound", lambda _m: None,
                             tuple(shrink * x for x in limit_scale))
            break
        except SynthesisError:
            if k == len(RETRY_TIGHTENING) - 1:
                raise
    lam = np.array([best.multipliers[k] for k in WEIGHT_NAMES])
    loop = closed_loop(plant, best.controller)
    var = lyapunov_rms(loop.A, loop.B, loop.C, "dual bound") ** 2
    c = (np.asarray(limit_scale, float) / rms_multiple) ** 2
    g = float(var[0] + lam @ (var[1:] - c))
    return Bound(math.sqrt(max(g, 0.0)), best.multipliers, tuple(limit_scale))


@dataclass(frozen=True)
class CarBound:
    """The bound on one car of the uncertainty box, with that car's passive random-road RMS."""

    car: str
    bound: Bound
    passive_rms: dict[str, float]


def car_bounds(vehicle: Vehicle, rms_multiple: float,
               tire_load_vs_passive: float | None = None) -> list[CarBound]:
    """:func:`dual_bound` on every car of ``codegen.model.variants.box``: its own plant, its own
    static load as the tyre-load limit and, with ``tire_load_vs_passive = k``, the tyre-load RMS
    also capped at k × that car's passive RMS (the tighter of the two). No controller, fixed or
    scheduled by payload, meeting those limits on a car reaches below that car's bound.
    """
    out = []
    for variant in box(vehicle):
        car = variant.vehicle(vehicle)
        plant = quarter_car(car, car.design_class, car.design_speed)
        passive = random_road_rms(plant, passive_controller(), car)
        scale = 1.0 if tire_load_vs_passive is None else min(
            tire_load_vs_passive * passive["tire_load_N"] * rms_multiple / car.static_load, 1.0)
        out.append(CarBound(variant.name, dual_bound(plant, rms_multiple, (1.0, scale, 1.0)),
                            passive))
    return out


@dataclass(frozen=True)
class FrontPoint:
    """One point of a swept bound: the swept quantity's RMS cap (SI) and the least RMS acc."""

    cap: float
    rms_body_acc: float


def bound_front(plant: Plant, vehicle: Vehicle, rms_multiple: float, swept: str,
                scales: tuple[float, ...] = FRONT_SCALES) -> list[FrontPoint]:
    """The lower bound with the RMS limit of ``swept`` ("stroke_m" or "tire_load_N") scaled.

    Scales whose dual problem the solver does not finish are left out.
    """
    index = LIMITED.index(swept)
    limit = {"stroke_m": vehicle.s_max, "tire_load_N": vehicle.static_load}[swept]
    out = []
    for s in scales:
        scale = tuple(float(s) if i == index else 1.0 for i in range(3))
        try:
            b = dual_bound(plant, rms_multiple, scale)
        except SynthesisError:
            continue
        out.append(FrontPoint(float(s) * limit / rms_multiple, b.rms_body_acc))
    return out


@dataclass(frozen=True)
class FamilyPoint:
    """One controller of the weight family: its weights and random-road RMS (SI)."""

    weights: dict[str, float]
    rms: dict[str, float]
    feasible: bool


def weight_family(plant: Plant, vehicle: Vehicle, rms_multiple: float, backoff: float | None,
                  decades: tuple[float, ...] = GRID_DECADES) -> list[FamilyPoint]:
    """Central H∞ controllers at γ = (1 + backoff) γ_opt (None: LQG) on a grid of z2 weights.

    ``feasible``: every random-road limit met (rms_multiple · RMS ≤ limit).
    """
    limits = {"stroke_m": vehicle.s_max, "tire_load_N": vehicle.static_load,
              "force_N": vehicle.f_max}
    out = []
    guess = None
    for point in itertools.product(decades, repeat=3):
        weights = {k: 10.0 ** p for k, p in zip(WEIGHT_NAMES, point, strict=True)}
        gp = weighted_plant(plant, weights)
        try:
            if backoff is None:
                gamma = math.inf
            else:
                guess = gamma_optimal(gp, 1e-3, guess)[1]
                gamma = (1.0 + backoff) * guess
            ctrl, _ = central_controller(gp, gamma, "family", "")
            rms = random_road_rms(plant, ctrl, vehicle)
        except (Infeasible, SynthesisError, ValueError):
            continue
        ok = all(rms_multiple * rms[q] <= limits[q] for q in LIMITED)
        out.append(FamilyPoint(weights, rms, ok))
    return out


def pareto(points: list[tuple[float, float]]) -> list[tuple[float, float]]:
    """The non-dominated points (smaller is better in both), sorted by the first coordinate."""
    front, best = [], math.inf
    for x, y in sorted(points):
        if y < best:
            front.append((x, y))
            best = y
    return front
