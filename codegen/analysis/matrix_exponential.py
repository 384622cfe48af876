"""The matrix exponential by scaling and squaring with the diagonal Padé approximant.

.. math:: e^{M} = \\big(e^{M / 2^s}\\big)^{2^s}, \\qquad
          e^{X} \\approx D(X)^{-1} N(X), \\quad N(X) = \\sum_{k=0}^{q} c_k X^k, \\quad
          D(X) = N(-X), \\quad c_k = \\frac{(2q - k)!\\, q!}{(2q)!\\, k!\\, (q - k)!}

with q = 6 and the smallest s ≥ 0 with ‖M / 2^s‖∞ < 1/2, where the [q/q] approximant's relative
error is at most 2^(3−2q) (q!)² / ((2q)! (2q + 1)!) = 3.4e-16. NumPy only: the bench discretises its
plant with this in the VM, where importing ``scipy.linalg`` took about 25 s of each process's start;
the design's discretisations use the same function, so one exponential serves design and bench
(``tests/codegen/test_matrix_exponential.py`` holds it against ``scipy.linalg.expm``).
"""

from __future__ import annotations

import math

import numpy as np

PADE_ORDER = 6
_COEFFS = tuple(math.factorial(2 * PADE_ORDER - k) * math.factorial(PADE_ORDER)
                / (math.factorial(2 * PADE_ORDER) * math.factorial(k)
                   * math.factorial(PADE_ORDER - k)) for k in range(PADE_ORDER + 1))


def expm(m: np.ndarray) -> np.ndarray:
    """e^M of a finite square matrix, or of each matrix of a stack (..., n, n), see the module
    docstring; each matrix has its own number of squarings, so its result does not depend on the
    others in the stack.

    Raises
    ------
    ValueError
        ``m`` is not a finite square matrix or stack of them.
    """
    m = np.asarray(m, float)
    if m.ndim < 2 or m.shape[-1] != m.shape[-2]:
        raise ValueError(f"expm: needs a square matrix or a stack of them, got shape {m.shape}")
    if not np.all(np.isfinite(m)):
        raise ValueError("expm: matrix entries must be finite")
    n = m.shape[-1]
    norms = np.abs(m).sum(axis=-1).max(axis=-1) if n else np.zeros(m.shape[:-2])
    # norm / 2^s = mantissa / 2 < 1/2
    squarings = np.maximum(np.frexp(norms)[1] + 1, 0)
    x = m / np.ldexp(1.0, squarings)[..., None, None]
    c = _COEFFS
    eye = np.eye(n)
    x2 = x @ x
    x4 = x2 @ x2
    x6 = x4 @ x2
    even = c[0] * eye + c[2] * x2 + c[4] * x4 + c[6] * x6      # N = even + odd, D = even − odd
    odd = x @ (c[1] * eye + c[3] * x2 + c[5] * x4)
    e = np.linalg.solve(even - odd, even + odd)
    for k in range(int(squarings.max(initial=0))):
        more = squarings > k
        if more.all():
            e = e @ e
        else:
            e[more] = e[more] @ e[more]
    return e
