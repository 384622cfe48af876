"""The continuous controller form every design is delivered in (see codegen.synthesis.design)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class ObserverController:
    """ẋ = A x + By y' + Bu u,  u_cmd = C x + Dy y'  — y' = y − Dyu·u (the D22-free measurements),
    u the force actually applied. No feed-through from u to u_cmd. A must be Hurwitz (it is the
    controller's own dynamics with the applied force as an external input: this is what lets the
    fixed-point part prove bounded states for any bounded inputs).

    Shapes: ``A`` nx×nx, ``By`` nx×ny, ``Bu`` nx×nu, ``C`` nu×nx, ``Dy`` nu×ny; for the quarter
    car ``ny = 2`` (deflection, acceleration) and ``nu = 1`` (force); ``nx = 0`` is allowed.
    """

    name: str
    A: np.ndarray
    By: np.ndarray
    Bu: np.ndarray
    C: np.ndarray
    Dy: np.ndarray
    description: str

    def __post_init__(self) -> None:
        nx, (nu, ny) = self.A.shape[0], self.Dy.shape
        expected = {"A": (nx, nx), "By": (nx, ny), "Bu": (nx, nu), "C": (nu, nx)}
        for key, shape in expected.items():
            value = getattr(self, key)
            if value.shape != shape:
                raise ValueError(f"controller {self.name}: {key} must be {shape}, "
                                 f"got {value.shape}")
            if not np.all(np.isfinite(value)):
                raise ValueError(f"controller {self.name}: {key} is not finite")

    @property
    def nx(self) -> int:
        """Number of controller states."""
        return self.A.shape[0]

    def spectral_abscissa(self) -> float:
        """max Re λ(A): < 0 means the controller's own dynamics are Hurwitz (−inf if nx = 0)."""
        return float(np.max(np.linalg.eigvals(self.A).real)) if self.nx else -np.inf

    def to_json(self) -> dict:
        """Plain lists, for summary.json and tests."""
        return {k: getattr(self, k).tolist() for k in ("A", "By", "Bu", "C", "Dy")} | {
            "name": self.name, "description": self.description}
