"""Run metrics: RMS, peaks, the paper's constraints and the body-acceleration PSD.

For a sampled signal x_1..x_N: RMS = √(Σ x_i² / N) (the paper's definition), peak = max |x_i|.
Constraints (Eqs. 26-28), judged on 3·RMS for random roads and on the peak for bumps::

    |zs − zu| ≤ S_max,    |kt (zu − zr)| < (ms + mu) g,    |fa| ≤ F_max.
"""

from __future__ import annotations

import math

import numpy as np
from scipy.signal import welch

from codegen.inputs.vehicle import Vehicle

SIGNALS = ("body_acc", "susp_defl", "tire_defl", "tire_load", "force")
# Floating-point slack so a force clamped exactly at F_max is "ok".
_LIMIT_SLACK = 1e-9


def rms(x: np.ndarray) -> float:
    """√(Σ x_i² / N); raises ValueError on an empty or non-finite signal."""
    x = _checked(x)
    return float(math.sqrt(np.mean(x * x)))


def peak(x: np.ndarray) -> float:
    """max |x_i|; raises ValueError on an empty or non-finite signal."""
    return float(np.max(np.abs(_checked(x))))


def _checked(x: np.ndarray) -> np.ndarray:
    x = np.asarray(x, dtype=float)
    if x.size == 0:
        raise ValueError("signal: empty")
    if not np.all(np.isfinite(x)):
        raise ValueError("signal: contains non-finite values (the closed loop diverged?)")
    return x


def summary(signals: dict[str, np.ndarray]) -> tuple[dict, dict]:
    """({name: RMS}, {name: peak}) over :data:`SIGNALS`."""
    return ({k: rms(signals[k]) for k in SIGNALS}, {k: peak(signals[k]) for k in SIGNALS})


def constraints(rms_values: dict, peak_values: dict, vehicle: Vehicle, judge: str) -> dict:
    """Verdicts on the three constraints; ``judge`` is ``"3rms"`` (random roads) or ``"peak"``."""
    if judge == "3rms":
        level = {k: 3.0 * v for k, v in rms_values.items()}
    elif judge == "peak":
        level = dict(peak_values)
    else:
        raise ValueError(f"judge: must be '3rms' or 'peak', got {judge!r}")
    return {
        "stroke_ok": bool(level["susp_defl"] <= vehicle.s_max),
        "tire_load_ok": bool(level["tire_load"] < vehicle.static_load),
        "force_ok": bool(level["force"] <= vehicle.f_max * (1 + _LIMIT_SLACK)),
        "judged_on": judge,
    }


def body_acc_psd(acc: np.ndarray, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """One-sided Welch PSD of body acceleration ((m/s²)²/Hz) against frequency (Hz).

    Segments of about 4 s (at most the signal) with Hann windows and 50 % overlap, so a 20 s run
    averages about nine segments and resolves 0.25 Hz.
    """
    acc = _checked(acc)
    nperseg = int(min(acc.size, round(4.0 / dt)))
    return welch(acc, fs=1.0 / dt, nperseg=nperseg)


def relative_error(value: float, reference: float) -> float:
    """|value − reference| / |reference| (inf when the reference is zero and value is not)."""
    if reference == 0:
        return 0.0 if value == 0 else math.inf
    return abs(value - reference) / abs(reference)
