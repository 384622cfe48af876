"""LQG (H2) bound: the best RMS body acceleration any linear controller on the same sensors can
reach while the random-road limits hold, found exactly through Lagrange duality.

Problem (variances of the normalised z2 of ``codegen.model.quarter_car``; ``m = rms_multiple``)::

    minimise  E[z̈s²]   subject to   E[z2_i²] ≤ c_i = 1/m²,   i ∈ {stroke, tyre load, force}

over all stabilising linear controllers. In the Youla parameter the variances are convex
quadratics, and the passive car is strictly feasible, so strong duality holds:

    g(λ) = min_K  E[z̈s²] + Σ λ_i (E[z2_i²] − c_i),      optimum = max_{λ ≥ 0} g(λ)

The inner minimum is the H2/LQG controller for z2 weights ρ_i = √λ_i (``codegen.synthesis.hinf`` at
γ = ∞), and ∂g/∂λ_i = E[z2_i²] − c_i at that controller (Danskin). g is concave: L-BFGS-B on
−g with that gradient finds λ*. The bound is solved with the limits tightened by
``BOUND_MARGIN`` so that the controller at λ* meets them strictly. The bump is not part of
this bound; ``design_all`` checks it for the resulting controller.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import scipy.optimize

from codegen.analysis.closed_loop import closed_loop, lyapunov_rms
from codegen.model.observer import ObserverController
from codegen.model.quarter_car import Plant
from codegen.synthesis.hinf import SynthesisError, central_controller
from codegen.synthesis.weights import WEIGHT_NAMES, weighted_plant

BOUND_MARGIN = 1e-5   # relative tightening of each variance limit
# Floor of the multipliers. At λ_stroke = λ_force = 0 the inner LQG problem is degenerate for
# soft vehicles (it cancels the spring: closed-loop poles on the imaginary axis, g not smooth) and
# L-BFGS-B stopped there with a limit broken. Any λ ≥ 0 gives a valid lower bound g(λ), so the
# floor only costs the (reported) duality gap, which stays below 1e-7.
LAMBDA_MIN = 1e-6


@dataclass(frozen=True)
class LqgBound:
    """The dual optimum: multipliers, weights, controller, variances and the dual gap."""

    multipliers: dict[str, float]
    weights: dict[str, float]
    controller: ObserverController
    rms_body_acc: float
    duality_gap: float
    iterations: int


def lqg_bound(plant: Plant, rms_multiple: float, description: str,
              progress: Callable[[str], None],
              limit_scale: tuple[float, float, float] = (1.0, 1.0, 1.0)) -> LqgBound:
    """Maximise g(λ) (module docstring) and return the LQG controller at λ*.

    ``limit_scale`` multiplies the RMS limits (stroke, tyre load, force): values below 1 give the
    exact optimum of a tightened problem (``design_all`` tightens the stroke until the sampled
    loop has its actuator margin).

    Raises
    ------
    SynthesisError
        The optimiser did not converge or the controller at λ* breaks a limit.
    """
    c = (1.0 - BOUND_MARGIN) / rms_multiple ** 2 * np.asarray(limit_scale, float) ** 2
    evaluations: dict[tuple, tuple[float, np.ndarray, ObserverController]] = {}

    def inner(lam: np.ndarray) -> tuple[float, np.ndarray, ObserverController]:
        key = tuple(np.round(lam, 12))
        if key not in evaluations:
            weights = {k: math.sqrt(max(v, 0.0)) for k, v in zip(WEIGHT_NAMES, lam, strict=True)}
            ctrl, _ = central_controller(weighted_plant(plant, weights, allow_zero=True),
                                         math.inf, "lqg", description)
            loop = closed_loop(plant, ctrl)
            var = lyapunov_rms(loop.A, loop.B, loop.C, "lqg") ** 2
            evaluations[key] = (float(var[0]), var[1:], ctrl)
        return evaluations[key]

    def negative_dual(lam: np.ndarray) -> tuple[float, np.ndarray]:
        acc, var, _ = inner(lam)
        return -(acc + float(lam @ (var - c))), -(var - c)

    result = scipy.optimize.minimize(negative_dual, x0=np.ones(3), jac=True, method="L-BFGS-B",
                                     bounds=[(LAMBDA_MIN, 1e6)] * 3,
                                     options={"ftol": 1e-12, "gtol": 1e-9, "maxiter": 200})
    lam = np.maximum(result.x, 0.0)
    acc, var, ctrl = inner(lam)
    dual = acc + float(lam @ (var - c))
    gap = acc - dual
    progress(f"  lqg bound: lambda = {np.array2string(lam, precision=4)} after {result.nit} "
             f"iterations, rms = {math.sqrt(acc):.4f}, duality gap {gap:.2e}")
    ratios = rms_multiple * np.sqrt(var) / np.asarray(limit_scale, float)
    if np.max(ratios) > 1.0:
        worst = WEIGHT_NAMES[int(np.argmax(ratios))]
        raise SynthesisError(f"lqg bound: optimiser stopped ({result.message}) with the "
                             f"{worst} limit broken ({np.max(ratios):.4f} x limit)")
    return LqgBound(multipliers=dict(zip(WEIGHT_NAMES, map(float, lam), strict=True)),
                    weights={k: math.sqrt(v) for k, v in zip(WEIGHT_NAMES, lam, strict=True)},
                    controller=ctrl, rms_body_acc=math.sqrt(acc), duality_gap=gap,
                    iterations=int(result.nit))
