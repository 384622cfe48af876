"""Quantise a discrete controller into the int32/int64 tables of docs/architecture.md, with proofs.

Signals and scales. Inputs are the raw DBC counts y_j (SI = input_scale_j · y_j, any int16), the
applied force the raw count u (|u| ≤ force_limit_raw, SI = force_scale · u). State i is stored as
x_i = ξ_i / 2^(e_i): a Q(31−f).f number with f = −e_i, e_i chosen from the ℓ1 (peak-to-peak) gain of
the state so that its worst case over every input sequence (any raw sensor value of the signal's
width, any |u| ≤ force_limit_raw) is between 2^29 and 2^30.

Coefficients. Row i of the state update (and the output row) is a real vector r; the common row
shift s is the largest for which every round(r_j 2^s) fits int32 and the int64 accumulator bound

    Σ_j |round(r_j 2^s)| · m_j + 2^(s−1) ≤ INT64_MAX

holds, where m_j = 2^31 for a state (any int32, so the bound needs no assumption), 2^15 for a sensor
input and force_limit_raw for the force. The C therefore cannot overflow for any int32 state at all.

State proof. With the quantised coefficients the raw states obey exactly (while no sat32 acts)
x⁺ = A_q x + G_q w + ε, |ε_i| ≤ ½ (rshr rounding), so from x_0 = 0

    |x_i,k| ≤ Σ_t (|A_qᵗ G_q| m)_i + ½ Σ_t (|A_qᵗ| 1)_i      (ℓ1 norms of the impulse responses)

computed to convergence with a rigorous tail bound (:func:`l1_rows`); the tables are accepted only
when this bound, with a 1e-6 relative margin for float64 summation error, is below INT32_MAX, which
also proves by induction that sat32 never acts on a state.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import scipy.linalg

from codegen.analysis.discretize import DiscreteController
from codegen.implement.fixedpoint import INT32_MAX, INT64_MAX, MAX_SHIFT, Bounds, FixedTables

STATE_TARGET_BITS = 30      # worst-case |x_i| is scaled into (2^29, 2^30]: one bit for the proof
BOUND_MARGIN = 1e-6         # relative allowance for float64 error in the ℓ1 sums
L1_REL_TOL = 1e-7           # stop summing when the tail bound is below this fraction
L1_MAX_STEPS = 5_000_000
CHUNK = 512               # impulse-response terms formed per matrix product


class QuantizationError(ValueError):
    """Tables that cannot be formed or whose overflow proof fails; the message names the row."""


@dataclass(frozen=True)
class L1Bound:
    """Rigorous upper bound on Σ_t |C Aᵗ M| m per output row; ``steps`` summed, ``tail`` added."""

    rows: np.ndarray
    steps: int
    tail: float


def l1_rows(a: np.ndarray, m: np.ndarray, weights: np.ndarray, c: np.ndarray | None = None
            ) -> L1Bound:
    """Upper bound on Σ_{t≥0} |C Aᵗ M| w (elementwise |·|, w ≥ 0), C = I by default.

    The sum runs to N; the tail Σ_{t≥N} is bounded with P, a power of two with ‖A^P‖∞ = ρ < 1:
    |C A^(N+q) M| w ≤ |C A^q| v with v = |A^N M| w, so the tail is at most
    K ‖v‖∞ with K = Σ_{q<P} ‖C A^q‖∞ / (1 − ρ). Terms are formed CHUNK at a time from the stored
    powers A^0 .. A^(CHUNK−1).
    """
    a = np.asarray(a, float)
    n = a.shape[0]
    c = np.eye(n) if c is None else np.atleast_2d(np.asarray(c, float))
    w = np.asarray(weights, float)
    if np.max(np.abs(np.linalg.eigvals(a))) >= 1:
        raise QuantizationError("l1 bound: A is not Schur stable")
    period, power = 1, a.copy()
    while np.max(np.sum(np.abs(power), axis=1)) > 0.5:
        power, period = power @ power, period * 2
        if period > L1_MAX_STEPS:
            raise QuantizationError("l1 bound: A decays too slowly to bound (poles at |z| ≈ 1)")
    rho = float(np.max(np.sum(np.abs(power), axis=1)))
    chunk = min(CHUNK, period)
    powers = np.empty((chunk, n, n))
    powers[0] = np.eye(n)
    for q in range(1, chunk):
        powers[q] = powers[q - 1] @ a
    a_chunk = powers[-1] @ a
    total = np.zeros(c.shape[0])
    k_sum = 0.0
    y = np.asarray(m, float).reshape(n, -1).copy()
    cq = c.copy()  # C A^(jK), for the tail constant while jK < P
    step = 0
    while True:
        total += np.einsum("tij,j->i", np.abs(c @ (powers @ y)), w)
        if step < period:
            k_sum += float(np.sum(np.max(np.sum(np.abs(cq @ powers), axis=2), axis=1)))
            cq = cq @ a_chunk
        y = a_chunk @ y
        step += chunk
        if step % period == 0 and step >= period:
            tail = k_sum / (1 - rho) * float(np.max(np.abs(y) @ w))
            if tail <= L1_REL_TOL * max(float(np.max(total)), 1e-300):
                return L1Bound(total + tail, step, tail)
            if step >= L1_MAX_STEPS:
                raise QuantizationError(f"l1 bound: did not converge in {step} steps")


def quantize_row(r: np.ndarray, magnitudes: list[int], what: str) -> tuple[list[int], int, int]:
    """Largest common shift s for row r; returns (round(r 2^s), s, exact int64 sum bound).

    Bound = Σ |c_j| m_j + 2^(s−1): every partial sum and the rounding addition of rshr.
    """
    r = np.asarray(r, float)
    if not np.all(np.isfinite(r)):
        raise QuantizationError(f"{what}: coefficients are not finite")
    for s in range(MAX_SHIFT, -1, -1):
        coefs = [round(math.ldexp(float(v), s)) for v in r]
        if max(abs(c) for c in coefs) > INT32_MAX:
            continue
        bound = sum(abs(c) * mj for c, mj in zip(coefs, magnitudes, strict=True))
        bound += (1 << (s - 1)) if s else 0
        if bound <= INT64_MAX:
            return coefs, s, bound
    raise QuantizationError(f"{what}: no shift makes the coefficients fit int32 and the sum int64")


@dataclass(frozen=True)
class Proof:
    """Everything the overflow proof and the error promise rest on (raw units unless stated)."""

    state_bound: tuple[float, ...]      # ℓ1 bound of |x_i|, counts
    state_headroom_bits: tuple[float, ...]  # log2(INT32_MAX / bound)
    out_acc_bound: int
    state_acc_bound: tuple[int, ...]
    acc_headroom_bits: float            # log2(INT64_MAX / largest accumulator bound)
    l1_steps: int
    rounding_error_raw: float           # ½ + ½ Σ_t |C_q A_qᵗ| 1
    coefficient_error_raw: float        # ℓ1 of (quantised − float) over the full input range
    rounding_rms_raw: float             # noise model: independent uniform roundings, var 1/12

    @property
    def error_bound_raw(self) -> float:
        """Promised |u_fixed − u_float| (force counts) for the same y and applied-force input."""
        return self.rounding_error_raw + self.coefficient_error_raw


@dataclass(frozen=True)
class Quantized:
    """Tables, their proof and the float controller (raw-scaled coordinates) they approximate."""

    tables: FixedTables
    proof: Proof
    realization: str
    float_raw: DiscreteController   # same coordinates as the tables, real coefficients


def _scaled(dc: DiscreteController, input_scale, force_scale, state_exp) -> tuple:
    """Raw-unit real matrices: x = ξ / 2^e, y = y_SI / iy, u = u_SI / fs."""
    s = np.ldexp(1.0, np.asarray(state_exp, int))
    a = dc.A * s[None, :] / s[:, None]
    g = np.hstack([dc.B * np.asarray(input_scale)[None, :], dc.E * force_scale]) / s[:, None]
    c = dc.C * s[None, :] / force_scale
    h = dc.D * np.asarray(input_scale)[None, :] / force_scale
    return a, g, c, h


def quantize(dc: DiscreteController, input_scale, force_scale: float, force_limit_raw: int,
             input_limit_raw: int = 1 << 15) -> Quantized:
    """Scale, quantise and prove one realisation (module docstring); raises QuantizationError."""
    nx, ny = dc.nx, dc.B.shape[1]
    input_scale = tuple(float(v) for v in input_scale)
    w_raw = np.array([input_limit_raw] * ny + [force_limit_raw], float)
    g_si = np.hstack([dc.B * np.asarray(input_scale)[None, :], dc.E * force_scale])
    beta = l1_rows(dc.A, g_si, w_raw).rows
    if np.any(beta <= 1e-6 * np.max(beta)):  # (the tail bound is added to every row)
        raise QuantizationError(f"{dc.name}: a state is never excited (controller not minimal)")
    state_exp = [math.ceil(math.log2(b)) - STATE_TARGET_BITS for b in beta]
    a, g, c, h = _scaled(dc, input_scale, force_scale, state_exp)

    state_mag = [1 << 31] * nx
    in_mag = [input_limit_raw] * ny
    out_coef, out_shift, out_acc = quantize_row(np.hstack([c.ravel(), h.ravel()]),
                                                state_mag + in_mag, "out_coef")
    rows, shifts, accs = [], [], []
    for i in range(nx):
        coefs, s, acc = quantize_row(np.hstack([a[i], g[i]]), state_mag + in_mag +
                                     [force_limit_raw], f"state_coef[{i}]")
        rows.append(tuple(coefs))
        shifts.append(s)
        accs.append(acc)

    qa, qg, qc, qh = raw_matrices(rows, shifts, out_coef, out_shift)

    driven = l1_rows(qa, qg, w_raw)
    rounding = l1_rows(qa, np.eye(nx), np.full(nx, 0.5))
    state_bound = (driven.rows + rounding.rows) * (1 + BOUND_MARGIN)
    for i, b in enumerate(state_bound):
        if b + 1 > INT32_MAX:
            raise QuantizationError(f"state_coef[{i}]: proven bound {b:.4g} exceeds INT32_MAX")

    # float-vs-fixed: ½ output rounding + state rounding seen at the output + coefficient error
    round_out = 0.5 + l1_rows(qa, np.eye(nx), np.full(nx, 0.5), qc).rows[0]
    diff = l1_rows(np.block([[qa, np.zeros((nx, nx))], [np.zeros((nx, nx)), a]]),
                   np.vstack([qg, g]), w_raw, np.hstack([qc, -c])).rows[0]
    diff += float(np.abs(qh - h).ravel() @ w_raw[:ny])
    # the usual estimate next to the worst case: P = A_q P A_qᵀ + I/12, var = C_q P C_qᵀ + 1/12
    p = scipy.linalg.solve_discrete_lyapunov(qa, np.eye(nx) / 12)
    if np.linalg.norm(qa @ p @ qa.T - p + np.eye(nx) / 12) > 1e-9 * np.linalg.norm(p):
        raise QuantizationError("rounding noise: Lyapunov residual too large")
    rounding_rms = math.sqrt(float((qc @ p @ qc.T)[0, 0]) + 1 / 12)
    proof = Proof(
        state_bound=tuple(float(b) for b in state_bound),
        state_headroom_bits=tuple(math.log2(INT32_MAX / b) for b in state_bound),
        out_acc_bound=out_acc,
        state_acc_bound=tuple(accs),
        acc_headroom_bits=math.log2(INT64_MAX / max([out_acc, *accs])),
        l1_steps=max(driven.steps, rounding.steps),
        rounding_error_raw=float(round_out),
        coefficient_error_raw=float(diff) * (1 + BOUND_MARGIN),
        rounding_rms_raw=rounding_rms,
    )
    tables = FixedTables(
        nx=nx, ny=ny, out_coef=tuple(out_coef), out_shift=out_shift, state_coef=tuple(rows),
        state_shift=tuple(shifts), force_limit_raw=int(force_limit_raw), input_scale=input_scale,
        force_scale=float(force_scale), state_scale=tuple(math.ldexp(1.0, e) for e in state_exp),
        bounds=Bounds(state=tuple(math.ceil(b) for b in state_bound), out_acc=out_acc,
                      state_acc=tuple(accs)),
    )
    float_raw = DiscreteController(dc.name, a, g[:, :ny], c, h, g[:, ny:], dc.dt, dc.description)
    return Quantized(tables, proof, dc.name, float_raw)


def raw_matrices(state_coef, state_shift, out_coef, out_shift
                 ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The exact real matrices of the tables in counts: x⁺ = A_q x + G_q [y; u] (+ rounding),
    u_unsat = C_q x + H_q y (+ rounding), every coefficient divided by its row's 2^shift."""
    rows = np.array([np.ldexp(np.array(r, float), -s) for r, s in zip(state_coef, state_shift,
                                                                      strict=True)])
    nx = rows.shape[0]
    out = np.ldexp(np.array(out_coef, float), -out_shift)[None, :]
    return rows[:, :nx], rows[:, nx:], out[:, :nx], out[:, nx:]


def tables_to_controller(t: FixedTables, dt: float, name: str = "fixed") -> DiscreteController:
    """The linear map the tables implement (rounding ignored), in SI inputs, output and states.

    With the raw matrices of :func:`raw_matrices` and states ξ = 2^e x (``state_scale``):
    A = S A_q S⁻¹, B = S B_q / iy, E = S E_q / fs, C = fs C_q S⁻¹, D = fs D_q / iy.
    """
    qa, qg, qc, qh = raw_matrices(t.state_coef, t.state_shift, t.out_coef, t.out_shift)
    iy = np.asarray(t.input_scale)
    sc = np.asarray(t.state_scale if t.state_scale else np.ones(t.nx), float)
    return DiscreteController(
        name, sc[:, None] * qa / sc[None, :], sc[:, None] * qg[:, :t.ny] / iy[None, :],
        t.force_scale * qc / sc[None, :], t.force_scale * qh / iy[None, :],
        sc[:, None] * qg[:, t.ny:] / t.force_scale, dt)


def best_realization(realizations: list[DiscreteController], input_scale, force_scale: float,
                     force_limit_raw: int, input_limit_raw: int = 1 << 15
                     ) -> tuple[Quantized, dict[str, Quantized]]:
    """Quantise every candidate; keep the one with the smallest promised float-vs-fixed error."""
    done: dict[str, Quantized] = {}
    errors = []
    for r in realizations:
        try:
            done[r.name] = quantize(r, input_scale, force_scale, force_limit_raw, input_limit_raw)
        except QuantizationError as exc:
            errors.append(f"{r.name}: {exc}")
    if not done:
        raise QuantizationError("no realisation could be quantised: " + "; ".join(errors))
    best = min(done.values(), key=lambda q: q.proof.error_bound_raw)
    return best, done
