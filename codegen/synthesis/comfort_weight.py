"""C2: the frequency-weighted H∞ comparison design (the paper's reference [24] approach).

Reference [24] shapes the closed loop with a weighting function on body acceleration. We use the
ride-comfort weight of ISO 2631-1:1997 (Annex A, W_k, vertical), without its band-limiting 0.4 Hz
high-pass and 100 Hz low-pass, which lie outside the quarter car's band and would only add states:

    W(s) = H_t(s) · H_s(s)
    H_t(s) = (1 + s/ω3) / (1 + s/(Q4 ω4) + s²/ω4²)  (acceleration–velocity transition)
    H_s(s) = (ω5/ω6)² (1 + s/(Q5 ω5) + s²/ω5²) / (1 + s/(Q6 ω6) + s²/ω6²)  (upward step)

with f3 = f4 = 12.5 Hz, Q4 = 0.63, f5 = 2.37 Hz, Q5 = 0.91, f6 = 3.35 Hz, Q6 = 0.91 (ωi = 2π fi).
|W| is about 0.5 below 2 Hz, 1.0–1.1 over 4–12.5 Hz (the band where people are most sensitive to
vertical vibration) and falls as 1/f above. The z2 weights and the γ back-off are then searched
exactly as for C1 (``codegen.synthesis.weight_search``).
"""

from __future__ import annotations

import math

import numpy as np
import scipy.signal

from codegen.synthesis.weights import StateSpaceFilter

WK_PARAMETERS = {"f3_hz": 12.5, "f4_hz": 12.5, "q4": 0.63, "f5_hz": 2.37, "q5": 0.91,
                 "f6_hz": 3.35, "q6": 0.91}


def _series(first: tuple, second: tuple) -> tuple[np.ndarray, ...]:
    a1, b1, c1, d1 = first
    a2, b2, c2, d2 = second
    A = np.block([[a1, np.zeros((a1.shape[0], a2.shape[0]))], [b2 @ c1, a2]])
    return A, np.vstack([b1, b2 @ d1]), np.hstack([d2 @ c1, c2]), d2 @ d1


def comfort_weight() -> StateSpaceFilter:
    """ISO 2631-1 W_k (transition and upward step) as a 4-state filter (see module docstring)."""
    p = WK_PARAMETERS
    w3, w4, w5, w6 = (2 * math.pi * p[k] for k in ("f3_hz", "f4_hz", "f5_hz", "f6_hz"))
    transition = scipy.signal.tf2ss([w4 ** 2 / w3, w4 ** 2], [1.0, w4 / p["q4"], w4 ** 2])
    step = scipy.signal.tf2ss([1.0, w5 / p["q5"], w5 ** 2], [1.0, w6 / p["q6"], w6 ** 2])
    A, B, C, D = _series(transition, step)
    return StateSpaceFilter("ISO 2631-1 Wk (transition + upward step)", A, B, C, D)
