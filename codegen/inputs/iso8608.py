"""ISO 8608 road roughness classes and the filtered-white-noise road of the paper (Eqs. 3-6).

The road height obeys  ż_r(t) = −a1 z_r(t) + b1 W(t)  with unit-intensity white noise W and

    a1 = 2π n_c v,        b1 = 2π n_0 √(G_q(n_0) v),

v the vehicle speed (constant or v0 + a t), n_0 the reference and n_c the cut-off spatial frequency
and G_q(n_0) the displacement PSD of the class at n_0 (geometric mean of the class, m³).
"""

from __future__ import annotations

import math

# G_q(n_0) at n_0 = 0.1 m^-1, geometric mean of each ISO 8608 class (m^3).
ROAD_CLASSES: dict[str, float] = {
    "A": 16e-6,
    "B": 64e-6,
    "C": 256e-6,
    "D": 1024e-6,
    "E": 4096e-6,
    "F": 16384e-6,
    "G": 65536e-6,
    "H": 262144e-6,
}


def roughness(road_class: str) -> float:
    """G_q(n_0) of an ISO 8608 class (m³); raises ValueError naming the class if unknown."""
    try:
        return ROAD_CLASSES[road_class]
    except KeyError:
        raise ValueError(f"road class {road_class!r}: must be one of {sorted(ROAD_CLASSES)}"
                         ) from None


def road_coefficients(road_class: str, speed: float, n0: float, nc: float) -> tuple[float, float]:
    """(a1, b1) of Eq. 6 for a class at speed v (m/s): a1 = 2π n_c v, b1 = 2π n_0 √(G_q v)."""
    if not speed > 0:
        raise ValueError(f"speed: must be > 0 m/s, got {speed!r}")
    return 2 * math.pi * nc * speed, 2 * math.pi * n0 * math.sqrt(roughness(road_class) * speed)
