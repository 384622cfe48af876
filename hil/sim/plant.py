"""Quarter-car plant of the paper (Eqs. 1-2), discretised exactly for the bench's sample period.

State (deflection coordinates, so any road height is an equilibrium at rest)::

    x = [zs − zu,  żs,  zu − zr,  żu]

and the continuous model, with actuator force ``fa`` and road velocity ``żr``::

    ẋ1 = x2 − x4
    ẋ2 = (−ks x1 − cs (x2 − x4) + fa) / ms
    ẋ3 = x4 − żr
    ẋ4 = ( ks x1 + cs (x2 − x4) − kt x3 − fa) / mu

Over one step ``[t_k, t_k + h)`` the force is held (ZOH) and the road height is taken as the
straight line through its samples (first-order hold), so ``żr = (zr_{k+1} − zr_k)/h`` is constant
too. Both inputs are then piecewise constant and the step is exact::

    x_{k+1} = Φ x_k + Γ [fa_k, żr_k],   [[Φ, Γ], [0, I]] = expm([[Ac, Bc], [0, 0]] h).

The controller period ``T`` may be split into ``substeps`` plant steps ``h = T/substeps`` with the
road sampled on the finer grid; the force stays held over the whole period.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from codegen.analysis.discretize import zoh
from codegen.inputs.vehicle import Vehicle

STATE_NAMES = ("susp_defl_m", "body_vel_m_s", "tire_defl_m", "wheel_vel_m_s")


def continuous_model(vehicle: Vehicle) -> tuple[np.ndarray, np.ndarray]:
    """Continuous ``ẋ = Ac x + Bc [fa, żr]`` of the quarter-car (state as in the module docstring).

    Returns
    -------
    Ac : (4, 4) ndarray
    Bc : (4, 2) ndarray
        Column 0 is the actuator force (N), column 1 the road velocity żr (m/s).
    """
    ms, mu, ks, cs, kt = vehicle.ms, vehicle.mu, vehicle.ks, vehicle.cs, vehicle.kt
    ac = np.array([
        [0.0, 1.0, 0.0, -1.0],
        [-ks / ms, -cs / ms, 0.0, cs / ms],
        [0.0, 0.0, 0.0, 1.0],
        [ks / mu, cs / mu, -kt / mu, -cs / mu],
    ])
    bc = np.array([
        [0.0, 0.0],
        [1.0 / ms, 0.0],
        [0.0, -1.0],
        [-1.0 / mu, 0.0],
    ])
    return ac, bc


def discretise(ac: np.ndarray, bc: np.ndarray, h: float) -> tuple[np.ndarray, np.ndarray]:
    """Exact ZOH discretisation ``[[Φ, Γ], [0, I]] = expm([[Ac, Bc], [0, 0]] h)``, checked.

    The step is codegen's (one matrix exponential serves design and bench); the result is checked
    here against ``Ac Γ = (Φ − I) Bc``, which holds because Γ = ∫₀ʰ e^{Ac s} ds Bc.
    """
    if not (np.isfinite(h) and h > 0):
        raise ValueError(f"plant step h: must be a positive finite time, got {h!r}")
    phi, gamma = zoh(ac, bc, h)
    n = ac.shape[0]
    residual = np.abs(ac @ gamma - (phi - np.eye(n)) @ bc).max()
    if residual > 1e-9 * np.abs(bc).max() * max(1.0, np.abs(phi).max()):
        raise ArithmeticError(f"plant discretisation residual {residual:.3g} exceeds tolerance")
    return phi, gamma


@dataclass
class QuarterCar:
    """The quarter-car, stepped once per controller period with the force held.

    Parameters
    ----------
    vehicle : Vehicle
        Masses and stiffnesses (``codegen.inputs.vehicle.load_vehicle``).
    substeps : int
        Plant steps per controller period (road sampled at ``T/substeps``). 1 is exact for a road
        that is linear between controller samples.
    """

    vehicle: Vehicle
    substeps: int = 1

    def __post_init__(self) -> None:
        if isinstance(self.substeps, bool) or not isinstance(self.substeps, int) \
                or self.substeps < 1:
            raise ValueError(f"substeps: must be an integer >= 1, got {self.substeps!r}")
        self.period = self.vehicle.dt
        self.h = self.period / self.substeps
        self.ac, self.bc = continuous_model(self.vehicle)
        self.phi, self.gamma = discretise(self.ac, self.bc, self.h)
        # Body acceleration row: z̈s = acc_row · x + fa / ms (no direct road term).
        self.acc_row = self.ac[1].copy()
        self.x = np.zeros(4)

    def reset(self) -> None:
        """Back to rest (every deflection and velocity zero, whatever the road height)."""
        self.x = np.zeros(4)

    def body_acc(self, force: float) -> float:
        """z̈s at the current instant with ``force`` acting: ``(−ks x1 − cs (x2 − x4) + fa)/ms``."""
        return float(self.acc_row @ self.x) + force / self.vehicle.ms

    def advance(self, force: float, road: np.ndarray) -> None:
        """Advance one controller period with ``force`` held.

        Parameters
        ----------
        force : float
            Actuator force fa (N), held over the period.
        road : (substeps + 1,) ndarray
            Road heights at the start, the sub-step instants and the end of the period (m).
        """
        if road.shape != (self.substeps + 1,):
            raise ValueError(f"road: need {self.substeps + 1} heights per period, got {road.shape}")
        slopes = np.diff(road) / self.h
        x = self.x
        for slope in slopes:
            x = self.phi @ x + self.gamma[:, 0] * force + self.gamma[:, 1] * slope
        self.x = x
