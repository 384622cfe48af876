"""Linear closed-loop analysis: exact random-road RMS (Lyapunov) and bump peaks (simulation).

Closed loop of the continuous plant (``codegen.model.quarter_car.Plant``) and an
``ObserverController`` fed
with ``y' = y − Dyu u = Cy x + Dyw w``::

    u  = C xc + Dy y'
    ẋ  = A x + Bw w + Bu u,   ẋc = Ac xc + By y' + Bu_c u,   z = Cz x + Dzu u

Random road: with ``w`` unit-intensity white noise, the stationary covariance ``P`` of
``[x; xc]`` solves ``Acl P + P Aclᵀ + Bcl Bclᵀ = 0`` and ``RMS(z_i) = √(Ccl P Cclᵀ)_ii``; this
needs ``Dcl = 0`` (a white-noise feed-through would have infinite RMS). Bump (Eq. 30): the plant's
road state is made to follow the profile (``codegen.model.quarter_car.road_noise_for_profile``) and
the closed
loop is integrated exactly for a piecewise-linear input (first-order hold).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.linalg

from codegen.analysis.matrix_exponential import expm
from codegen.inputs.vehicle import Vehicle
from codegen.model.observer import ObserverController
from codegen.model.quarter_car import Plant, bump_profile, road_noise_for_profile

LYAPUNOV_RESIDUAL_TOL = 1e-8
# Physical quantities reported, in the order of Plant's z; the scale turns a z entry into SI units.
QUANTITIES = ("body_acc_m_s2", "stroke_m", "tire_load_N", "force_N")
LIMITED = QUANTITIES[1:]
FORCE = QUANTITIES.index("force_N")
# The ratio of the optional road-holding requirement ([design] tire_load_rms_max_vs_passive).
TIRE_LOAD_VS_PASSIVE = "rms:tire_load_vs_passive"
FREE_BLOCK = 100   # samples per product once a simulated loop runs free (simulate_many)


@dataclass(frozen=True)
class ClosedLoop:
    """``ξ̇ = A ξ + B w``, ``z = C ξ + D w`` with ``ξ = [x; xc]`` (unweighted z of the plant)."""

    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    D: np.ndarray


def closed_loop(plant: Plant, ctrl: ObserverController) -> ClosedLoop:
    """Interconnect plant and controller (see the module docstring); nx = 0 is the passive car."""
    Dy_Cy, Dy_Dyw = ctrl.Dy @ plant.Cy, ctrl.Dy @ plant.Dyw
    A = np.block([
        [plant.A + plant.Bu @ Dy_Cy, plant.Bu @ ctrl.C],
        [ctrl.By @ plant.Cy + ctrl.Bu @ Dy_Cy, ctrl.A + ctrl.Bu @ ctrl.C],
    ])
    B = np.vstack([plant.Bw + plant.Bu @ Dy_Dyw, ctrl.By @ plant.Dyw + ctrl.Bu @ Dy_Dyw])
    C = np.hstack([plant.Cz + plant.Dzu @ Dy_Cy, plant.Dzu @ ctrl.C])
    D = plant.Dzu @ Dy_Dyw
    return ClosedLoop(A, B, C, D)


def output_scales(vehicle: Vehicle) -> np.ndarray:
    """Factors turning Plant's z = [z̈s, stroke/Smax, load/static, fa/Fmax] into SI units."""
    return np.array([1.0, vehicle.s_max, vehicle.static_load, vehicle.f_max])


def spectral_abscissa(matrix: np.ndarray) -> float:
    """max Re λ (−inf for an empty matrix)."""
    return float(np.max(np.linalg.eigvals(matrix).real)) if matrix.size else -np.inf


def lyapunov_rms(A: np.ndarray, B: np.ndarray, C: np.ndarray, label: str) -> np.ndarray:
    """RMS of ``z = C ξ`` for ``ξ̇ = A ξ + B w``, w unit-intensity white noise.

    ``A P + P Aᵀ + B Bᵀ = 0``, ``RMS(z_i) = √(C P Cᵀ)_ii``; the residual is checked.
    """
    if spectral_abscissa(A) >= 0:
        raise ValueError(f"{label}: closed loop is unstable")
    # Solved in diagonally balanced coordinates ξ = T ξ̃: the loops mix 0.1 rad/s and 700 rad/s
    # modes and metres with newtons, which costs the unbalanced solve about four digits.
    _, (scale, _) = scipy.linalg.matrix_balance(A, permute=False, separate=True)
    Ab = A * (1.0 / scale)[:, None] * scale[None, :]
    Bb, Cb = B / scale[:, None], C * scale[None, :]
    Q = Bb @ Bb.T
    P = scipy.linalg.solve_continuous_lyapunov(Ab, -Q)
    # backward-error normalisation ‖AP + PAᵀ + Q‖ / (2‖A‖‖P‖ + ‖Q‖), as for Bartels–Stewart
    residual = np.linalg.norm(Ab @ P + P @ Ab.T + Q) / (
        2 * np.linalg.norm(Ab) * np.linalg.norm(P) + np.linalg.norm(Q))
    if not residual <= LYAPUNOV_RESIDUAL_TOL:
        raise ValueError(f"{label}: Lyapunov residual {residual:.1e} too large")
    return np.sqrt(np.maximum(np.einsum("ij,jk,ik->i", Cb, P, Cb), 0.0))


def _white_noise_loop(plant: Plant, ctrl: ObserverController) -> ClosedLoop:
    loop = closed_loop(plant, ctrl)
    if np.any(loop.D != 0):
        raise ValueError(f"{ctrl.name}: sensor noise feeds z directly (Dy != 0): RMS is infinite")
    return loop


def random_road_rms(plant: Plant, ctrl: ObserverController, vehicle: Vehicle) -> dict[str, float]:
    """Stationary RMS of body acceleration, stroke, dynamic tyre load and force (SI).

    Raises ``ValueError`` if the closed loop is unstable or white noise feeds an output directly.
    """
    loop = _white_noise_loop(plant, ctrl)
    rms = lyapunov_rms(loop.A, loop.B, loop.C, ctrl.name) * output_scales(vehicle)
    return dict(zip(QUANTITIES, map(float, rms), strict=True))


def comfort_rms(plant: Plant, ctrl: ObserverController, weight) -> float:
    """Frequency-weighted RMS body acceleration (m/s²), e.g. ISO 2631 Wk, on the plant's road.

    The weight ``(A_f, B_f, C_f, D_f)`` (``codegen.synthesis.weights.StateSpaceFilter``) is
    appended to the
    closed loop, driven by its body-acceleration output (which has no white-noise feed-through).
    """
    loop = _white_noise_loop(plant, ctrl)
    n, nf = loop.A.shape[0], weight.nx
    acc = loop.C[:1]
    A = np.block([[loop.A, np.zeros((n, nf))], [weight.B @ acc, weight.A]])
    B = np.vstack([loop.B, np.zeros((nf, loop.B.shape[1]))])
    C = np.hstack([weight.D @ acc, weight.C])
    return float(lyapunov_rms(A, B, C, ctrl.name)[0])


def simulate(loop: ClosedLoop, w: np.ndarray, dt: float) -> np.ndarray:
    """Outputs z_k of ``ξ̇ = A ξ + B w`` from ξ(0) = 0 with w linear between samples (exact FOH).

    ``w`` is (N, nw) at t_k = k dt; returns (N, nz).
    """
    return simulate_many([loop], w, dt)[0]


def simulate_many(loops: list[ClosedLoop], w: np.ndarray, dt: float) -> np.ndarray:
    """:func:`simulate` for several loops of the same shape on the same input, stepped together
    (one batched matrix product per step instead of one per loop); returns (loops, N, nz)."""
    n, m = loops[0].B.shape
    # exp([[A, B, 0], [0, 0, I/dt], [0, 0, 0]] dt) holds the FOH input matrices (Franklin &
    # Powell), every loop's in one call
    big = np.zeros((len(loops), n + 2 * m, n + 2 * m))
    big[:, :n, :n] = [loop.A for loop in loops]
    big[:, :n, n:n + m] = [loop.B for loop in loops]
    big[:, n:n + m, n + m:] = np.eye(m) / dt
    phi = expm(big * dt)
    ad, g1, g2 = phi[:, :n, :n], phi[:, :n, n:n + m], phi[:, :n, n + m:]
    # ξ_{k+1} = ad ξ_k + b0 w_k + b1 w_{k+1}; the input terms are formed for all k at once
    drive = (w[:-1] @ (g1 - g2).transpose(0, 2, 1) + w[1:] @ g2.transpose(0, 2, 1))[..., None]
    c = np.array([loop.C for loop in loops])
    # Stepped while the input moves; after its last non-zero sample the loop runs free,
    # ξ_{k+j} = ad^j ξ_k, and is propagated FREE_BLOCK samples per product with the stacked
    # powers [C ad; …; C ad^m; ad^m] (a bump is over in a tenth of the run).
    moving = np.flatnonzero(np.any(w != 0, axis=1))
    last = min(int(moving[-1]) + 1 if moving.size else 0, len(w) - 1)
    states = np.zeros((len(loops), last + 1, n, 1))
    for k in range(last):
        states[:, k + 1] = ad @ states[:, k] + drive[:, k]
    z = states[..., 0] @ c.transpose(0, 2, 1)
    tail = len(w) - 1 - last
    if tail:
        m = min(FREE_BLOCK, tail)
        powers = [ad]
        for _ in range(m - 1):
            powers.append(ad @ powers[-1])
        stacked = np.concatenate([c @ p for p in powers] + [powers[-1]], axis=1)
        nz, x, out = c.shape[1], states[:, -1], []
        for _ in range(-(-tail // m)):
            y = stacked @ x
            out.append(y[:, :m * nz, 0].reshape(len(loops), m, nz))
            x = y[:, m * nz:]
        z = np.concatenate([z, *out], axis=1)[:, :len(w)]
    return z + w @ np.array([loop.D for loop in loops]).transpose(0, 2, 1)


def bump_peaks(plant: Plant, ctrl: ObserverController, vehicle: Vehicle, height: float,
               length: float, speed: float, duration: float, dt: float,
               static_force: float = 0.0) -> dict[str, float]:
    """Peak |body acc|, |stroke|, |dynamic tyre load|, |force| (SI) over the Eq. 30 bump.

    The road crosses the bump in ``length / speed`` s; ``duration`` must cover the settling after.
    The force peak is of the whole force ``max_t |u_s + u(t)|``, ``u_s = static_force`` the force
    the controller holds at rest on this car (0 at its design point).
    """
    return bump_peaks_many([plant], ctrl, [vehicle], height, length, speed, duration, dt,
                           [static_force])[0]


def bump_peaks_many(plants: list[Plant], ctrl: ObserverController, vehicles: list[Vehicle],
                    height: float, length: float, speed: float, duration: float, dt: float,
                    static_forces: list[float] | None = None) -> list[dict[str, float]]:
    """:func:`bump_peaks` of one controller on several cars (same road, same plant shape);
    ``static_forces`` one per car (None: all 0)."""
    if not duration > length / speed:
        raise ValueError(f"bump_peaks: duration {duration!r} s is shorter than the bump "
                         f"({length / speed:.3f} s)")
    t = np.arange(0.0, duration, dt)
    zr, zr_dot = bump_profile(t, height, length, speed)
    w = np.zeros((len(t), plants[0].Bw.shape[1]))
    w[:, 0] = road_noise_for_profile(plants[0], zr, zr_dot)
    z = simulate_many([closed_loop(p, ctrl) for p in plants], w, dt)
    static = np.zeros((len(plants), len(QUANTITIES)))
    if static_forces is not None:
        static[:, FORCE] = static_forces
    return [dict(zip(QUANTITIES, map(float, np.max(np.abs(zi * output_scales(v) + s), axis=0)),
                     strict=True)) for zi, v, s in zip(z, vehicles, static, strict=True)]


def passive_controller() -> ObserverController:
    """The passive suspension as a controller with no states and u = 0."""
    return ObserverController(name="passive", A=np.zeros((0, 0)), By=np.zeros((0, 2)),
                              Bu=np.zeros((0, 1)), C=np.zeros((1, 0)), Dy=np.zeros((1, 2)),
                              description="passive suspension (no actuator force)")


@dataclass(frozen=True)
class Scenarios:
    """The design scenarios every controller must pass (``[design]`` of the vehicle file).

    Random road: ``rms_multiple · RMS ≤ limit`` for stroke, tyre load and force and, when
    ``tire_load_vs_passive`` is set (``[design] tire_load_rms_max_vs_passive``), also
    ``RMS(tyre load) ≤ tire_load_vs_passive · RMS(tyre load of the passive car)`` on the same car.
    Bump (Eq. 30): ``peak ≤ limit`` for stroke, tyre load and force.
    """

    rms_multiple: float
    bump_height: float
    bump_length: float
    bump_speed: float
    bump_duration: float
    bump_step: float
    tire_load_vs_passive: float | None = None


@dataclass(frozen=True)
class Assessment:
    """RMS (random road), peaks (bump, None if not simulated) and limit ratios (≤ 1 passes);
    ``static_force_N``: the force the controller holds at rest on this car, inside the force
    ratios and the force peak."""

    rms: dict[str, float]
    bump: dict[str, float] | None
    ratios: dict[str, float]
    static_force_N: float = 0.0

    @property
    def worst(self) -> tuple[str, float]:
        """The constraint closest to (or furthest over) its limit, and its ratio."""
        name = max(self.ratios, key=self.ratios.__getitem__)
        return name, self.ratios[name]

    def to_json(self) -> dict:
        """Plain dict for summary.json."""
        return {"rms": self.rms, "bump_peak": self.bump, "limit_ratios": self.ratios,
                "static_force_N": self.static_force_N}


def limits(vehicle: Vehicle) -> dict[str, float]:
    """Stroke, dynamic-tyre-load and force limits (SI), keyed like :data:`LIMITED`."""
    return {"stroke_m": vehicle.s_max, "tire_load_N": vehicle.static_load,
            "force_N": vehicle.f_max}


def assess(plant: Plant, ctrl: ObserverController, vehicle: Vehicle, scenarios: Scenarios,
           with_bump: bool = True, passive_rms: dict[str, float] | None = None,
           static_force: float = 0.0) -> Assessment:
    """Random-road RMS and (optionally) bump peaks of a controller, with limit ratios.

    Ratios: ``rms:<q> = (|s_q| + rms_multiple · RMS(q)) / limit(q)``, ``bump:<q> = max_t |s_q +
    q(t)| / limit(q)``, with ``s_q`` the static part: ``static_force`` (N, the force the controller
    holds at rest on this car, away from its design point) for the force, 0 for the rest (the
    random road and the bump move about the car's rest) and, with
    ``scenarios.tire_load_vs_passive = k``, ``rms:tire_load_vs_passive = RMS(load) /
    (k · RMS_passive(load))`` (:data:`TIRE_LOAD_VS_PASSIVE`). ``passive_rms``: the passive car's
    :func:`random_road_rms` on this plant when the caller has it (else it is computed).
    """
    rms = random_road_rms(plant, ctrl, vehicle)
    limit = limits(vehicle)
    static = {q: 0.0 for q in LIMITED} | {"force_N": abs(static_force)}
    ratios = {f"rms:{q}": (static[q] + scenarios.rms_multiple * rms[q]) / limit[q]
              for q in LIMITED}
    if scenarios.tire_load_vs_passive is not None:
        passive = passive_rms or random_road_rms(plant, passive_controller(), vehicle)
        ratios[TIRE_LOAD_VS_PASSIVE] = rms["tire_load_N"] / (
            scenarios.tire_load_vs_passive * passive["tire_load_N"])
    bump = None
    if with_bump:
        bump = bump_peaks(plant, ctrl, vehicle, scenarios.bump_height, scenarios.bump_length,
                          scenarios.bump_speed, scenarios.bump_duration, scenarios.bump_step,
                          static_force)
        ratios |= {f"bump:{q}": bump[q] / limit[q] for q in LIMITED}
    return Assessment(rms, bump, ratios, static_force)
