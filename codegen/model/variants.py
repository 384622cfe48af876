"""The cars a controller must serve: the vertices and interior points of the uncertainty box.

A variant is the nominal vehicle with its physical parameters replaced::

    ms = m,   mu = mu_0 (1 + δu tol_u),   cs = cs_0 (1 + δc tol_c),   kt = kt_0 (1 + δt tol_t),
    ks = ks_0 (1 + δk tol_k)              (coil: the spring does not see the load)
    ks = ks_0 (m / ms_0) (1 + δk tol_k)   (air: constant body frequency)
    fa = bandwidth of the first-order actuator in [fa_min, fa_max]   (when the box has that axis)

with m in [m_min, m_max] and every δ in [−1, 1]; the vertices take every combination of the ends
of each interval that is not a point. Interior points draw m and δ uniformly and fa
log-uniformly (a bandwidth is a scale). The paper's Sec. 4.3 box is m = ms_0 (1 + 0.4 δm),
ks = ks_0 (1 + 0.1 δk).
"""

from __future__ import annotations

import dataclasses
import itertools
from dataclasses import dataclass

import numpy as np

from codegen.inputs.vehicle import Uncertainty, Vehicle

INTERIOR_SEED = 20221710  # fixed: the interior points are the same on every run
# The bandwidths of the interior points come from their own stream, so adding the actuator axis
# left the other parameters of every interior point where they were.
BANDWIDTH_SEED = INTERIOR_SEED + 1


@dataclass(frozen=True)
class Variant:
    """One car of the box: its name (for reports) and its physical parameters (SI)."""

    name: str
    ms: float
    mu: float
    ks: float
    cs: float
    kt: float
    bandwidth_hz: float | None = None  # actuator; None: the nominal's [actuator] bandwidth_hz

    def vehicle(self, nominal: Vehicle) -> Vehicle:
        """``nominal`` with this car's parameters (everything else, limits included, kept)."""
        act = nominal.actuator if self.bandwidth_hz is None else dataclasses.replace(
            nominal.actuator, bandwidth_hz=self.bandwidth_hz)
        return dataclasses.replace(nominal, ms=self.ms, mu=self.mu, ks=self.ks, cs=self.cs,
                                   kt=self.kt, actuator=act)


def variant(nominal: Vehicle, mass: float | None = None, spring: float = 0.0,
            damping: float = 0.0, tire: float = 0.0, unsprung: float = 0.0,
            bandwidth: float | None = None, name: str | None = None) -> Variant:
    """The car with sprung mass ``mass`` (kg, default nominal), normalised deviations δ in
    [−1, 1] of each tolerance of ``nominal.uncertainty`` (all zero: the nominal car) and an
    actuator of ``bandwidth`` Hz (None: the nominal's)."""
    unc = nominal.uncertainty or Uncertainty((nominal.ms, nominal.ms))
    m = nominal.ms if mass is None else float(mass)
    ks = nominal.ks * (m / nominal.ms if unc.spring_law == "air" else 1.0)
    label = name or (f"ms {m:g} kg, ks {spring:+g}, cs {damping:+g}, kt {tire:+g}, "
                     f"mu {unsprung:+g}" + ("" if bandwidth is None else
                                            f", act {bandwidth:.4g} Hz"))
    return Variant(label, m, nominal.mu * (1 + unsprung * unc.unsprung_mass),
                   ks * (1 + spring * unc.spring_rate), nominal.cs * (1 + damping * unc.damping),
                   nominal.kt * (1 + tire * unc.tire_stiffness),
                   None if bandwidth is None else float(bandwidth))


def _axes(unc: Uncertainty) -> list[tuple[str, tuple]]:
    """(parameter, values at the ends) for every interval of the box that is not a point."""
    lo, hi = unc.sprung_mass_range
    axes: list[tuple[str, tuple]] = [("mass", (lo, hi) if hi > lo else (lo,))]
    for key, tol in (("spring", unc.spring_rate), ("damping", unc.damping),
                     ("tire", unc.tire_stiffness), ("unsprung", unc.unsprung_mass)):
        axes.append((key, (-1.0, 1.0) if tol > 0 else (0.0,)))
    bw = unc.actuator_bandwidth_hz
    axes.append(("bandwidth", (None,) if bw is None else tuple(sorted(set(bw)))))
    return axes


def vertices(nominal: Vehicle) -> list[Variant]:
    """Every vertex of the box (2^d for d non-point intervals); the nominal car alone when the
    vehicle file has no [uncertainty]."""
    if nominal.uncertainty is None:
        return [variant(nominal, name="nominal")]
    axes = _axes(nominal.uncertainty)
    return [variant(nominal, **dict(zip([k for k, _ in axes], combo, strict=True)))
            for combo in itertools.product(*(values for _, values in axes))]


def interior(nominal: Vehicle, count: int | None = None) -> list[Variant]:
    """``count`` (default the file's ``interior_points``) seeded uniform points inside the box."""
    unc = nominal.uncertainty
    if unc is None:
        return []
    n = unc.interior_points if count is None else count
    rng = np.random.default_rng(INTERIOR_SEED)
    lo, hi = unc.sprung_mass_range
    bw = unc.actuator_bandwidth_hz
    log_bw = np.random.default_rng(BANDWIDTH_SEED).uniform(*np.log(bw or (1.0, 1.0)), n)
    out = []
    for i in range(n):
        d = rng.uniform(-1.0, 1.0, 4)
        out.append(variant(nominal, float(rng.uniform(lo, hi)), *(float(x) for x in d),
                           bandwidth=None if bw is None else float(np.exp(log_bw[i]))))
    return out


def box(nominal: Vehicle) -> list[Variant]:
    """The nominal car, then every vertex, then the interior points: what every check runs on."""
    corners = vertices(nominal) if nominal.uncertainty is not None else []
    return [variant(nominal, name="nominal"), *corners, *interior(nominal)]
