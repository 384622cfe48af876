"""Weighted generalised plant: quarter car + weights on the constrained outputs z2 (+ optional
frequency weight on body acceleration), in the form ``codegen.synthesis.hinf`` synthesises.

With z2 weights ``ρ = (ρ_s, ρ_t, ρ_f)`` the performance output is

    z_ρ = [ W(s) z̈s,  ρ_s (zs−zu)/Smax,  ρ_t kt(zu−zr)/((ms+mu)g),  ρ_f fa/Fmax ]

``W(s) = 1`` for C1 and LQG; for C2, ``W = (Aw, Bw, Cw, Dw)`` is appended as extra states driven by
``z̈s = Cz[0] x + Dzu[0] u``. Measurements are ``y' = y − Dyu u = Cy x + Dyw w`` (D22 = 0).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

from codegen.model.quarter_car import Plant
from codegen.synthesis.hinf import GeneralisedPlant

WEIGHT_NAMES = ("stroke", "tire_load", "force")


@dataclass(frozen=True)
class StateSpaceFilter:
    """SISO ``ẋw = Aw xw + Bw v``, ``W v = Cw xw + Dw v`` (a frequency weight)."""

    name: str
    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    D: np.ndarray

    @property
    def nx(self) -> int:
        """Number of filter states."""
        return self.A.shape[0]

    def gain(self, freq_hz: np.ndarray) -> np.ndarray:
        """|W(j 2π f)|."""
        out = []
        for f in np.atleast_1d(freq_hz):
            s = 2j * np.pi * f
            out.append(abs((self.C @ np.linalg.solve(s * np.eye(self.nx) - self.A, self.B)
                            + self.D).item()))
        return np.array(out)


def weighted_plant(plant: Plant, weights: dict[str, float],
                   body_acc_filter: StateSpaceFilter | None = None,
                   allow_zero: bool = False) -> GeneralisedPlant:
    """Generalised plant for weights ``{"stroke", "tire_load", "force"}`` (> 0, or ≥ 0 with
    ``allow_zero``: a zero weight drops that output from the cost)."""
    for key in WEIGHT_NAMES:
        value = weights.get(key)
        ok = value is not None and np.isfinite(value) and (value >= 0 if allow_zero else value > 0)
        if not ok:
            rule = ">= 0" if allow_zero else "> 0"
            raise ValueError(f"weighted_plant: weight {key!r} must be finite and {rule}, "
                             f"got {value!r}")
    scale = np.array([weights[k] for k in WEIGHT_NAMES])
    Cz2, Dz2 = plant.Cz[1:] * scale[:, None], plant.Dzu[1:] * scale[:, None]
    if body_acc_filter is None:
        return GeneralisedPlant(A=plant.A, B1=plant.Bw, B2=plant.Bu,
                                C1=np.vstack([plant.Cz[:1], Cz2]), C2=plant.Cy,
                                D12=np.vstack([plant.Dzu[:1], Dz2]), D21=plant.Dyw)
    f, n, nf = body_acc_filter, plant.nx, body_acc_filter.nx
    acc_x, acc_u = plant.Cz[:1], plant.Dzu[:1]
    A = np.block([[plant.A, np.zeros((n, nf))], [f.B @ acc_x, f.A]])
    B1 = np.vstack([plant.Bw, np.zeros((nf, plant.Bw.shape[1]))])
    B2 = np.vstack([plant.Bu, f.B @ acc_u])
    C1 = np.vstack([np.hstack([f.D @ acc_x, f.C]), np.hstack([Cz2, np.zeros((3, nf))])])
    D12 = np.vstack([f.D @ acc_u, Dz2])
    C2 = np.hstack([plant.Cy, np.zeros((plant.Cy.shape[0], nf))])
    return GeneralisedPlant(A=A, B1=B1, B2=B2, C1=C1, C2=C2, D12=D12, D21=plant.Dyw)


# The slow body load every design is synthesised against (module of with_body_load): a 0.1 g
# body force (braking, cornering, payload shift) below 0.5 Hz.
BODY_LOAD_G = 0.1
BODY_LOAD_HZ = 0.5


def with_body_load(plant: Plant, ms: float, g: float, fraction: float = BODY_LOAD_G,
                   corner_hz: float = BODY_LOAD_HZ) -> Plant:
    """The plant with a slow external body force as one more disturbance (synthesis only).

    ``ẋL = −ωL xL + wL``, ``F = F_L ωL xL`` (DC gain F_L = fraction · ms g), F on the body::

        z̈s += F / ms   (state row 1, the accelerometer and the body-acceleration output)

    The road alone never asks for static stiffness (it moves the whole car at DC), so an
    RMS-optimal design cancels the spring. Through the stroke weight this load makes a soft
    suspension at low frequency costly: the H∞ bound holds at every frequency, so at DC the
    stiffness the loop keeps is at least ``ρ_s F_L / (Smax γ)``.
    """
    n, omega = plant.nx, 2 * np.pi * corner_hz
    gain = fraction * ms * g * omega / ms
    A = np.block([[plant.A, np.zeros((n, 1))], [np.zeros((1, n)), np.array([[-omega]])]])
    A[1, n] = gain
    Bw = np.block([[plant.Bw, np.zeros((n, 1))], [np.zeros((1, plant.Bw.shape[1])),
                                                  np.ones((1, 1))]])
    Bu = np.vstack([plant.Bu, [[0.0]]])
    Cy = np.hstack([plant.Cy, np.zeros((plant.Cy.shape[0], 1))])
    Cy[1, n] = gain
    Cz = np.hstack([plant.Cz, np.zeros((plant.Cz.shape[0], 1))])
    Cz[0, n] = gain
    Dyw = np.hstack([plant.Dyw, np.zeros((plant.Dyw.shape[0], 1))])
    return dataclasses.replace(plant, A=A, Bw=Bw, Bu=Bu, Cy=Cy, Dyw=Dyw, Cz=Cz)
