"""The design's floating point, pinned, so that one vehicle file gives the same tables everywhere.

A design turns last-bit differences of BLAS, LAPACK and NumPy into different table entries: the
γ bisection and the weight search decide on thresholds, so one rounding changes the ninth digit
of a coefficient (measured: OpenBLAS's Sandybridge kernels against its Haswell ones change 66
lines of ``firmware/generated``). Both libraries choose their code for the CPU when they load:
OpenBLAS its kernels (one copy each in NumPy, SciPy and Slycot), NumPy its SIMD loops (AVX-512
beside AVX2). So this module, imported by ``codegen/__init__`` before anything loads NumPy,
pins them for the process and its children:

=========================  ==========================  =======================================
variable                   value                       effect
=========================  ==========================  =======================================
OPENBLAS_CORETYPE          Haswell                     AVX2 + FMA kernels (every x86-64-v3 CPU)
NPY_DISABLE_CPU_FEATURES   X86_V4 AVX512_ICL …         NumPy's loops up to AVX2 (X86_V3)
OPENBLAS_NUM_THREADS       1                           one summation order per BLAS call
=========================  ==========================  =======================================

A variable already set is left as it is, and :func:`state` then tells: the CLI refuses to
compare with committed output under other numerics (``codegen.cli``), and the design cache keys
on :func:`state`. On a CPU without AVX2 and FMA, or not x86-64, nothing is pinned (Haswell kernels
would stop it with an illegal instruction); its tables are its own.
"""

from __future__ import annotations

import ctypes
import os
import platform
import sys

OPENBLAS_CORE = "Haswell"
NUMPY_LEVEL = "X86_V3"
# NumPy's dispatch targets above NUMPY_LEVEL (numpy._core._multiarray_umath.__cpu_dispatch__).
NUMPY_ABOVE = ("X86_V4", "AVX512_ICL", "AVX512_SPR")
PINS = {"OPENBLAS_CORETYPE": OPENBLAS_CORE,
        "NPY_DISABLE_CPU_FEATURES": " ".join(NUMPY_ABOVE),
        "OPENBLAS_NUM_THREADS": "1"}
# the CPU flags (Linux /proc/cpuinfo) the Haswell kernels and X86_V3 loops need
NEEDS = ("avx2", "fma", "bmi2")


class NumericsError(RuntimeError):
    """The process does not run the pinned numerics (the message names the variable)."""


def cpu_flags() -> set[str]:
    """The CPU's feature flags (Linux); empty where they cannot be read."""
    try:
        with open("/proc/cpuinfo", encoding="ascii", errors="replace") as f:
            for line in f:
                if line.startswith("flags"):
                    return set(line.split(":", 1)[1].split())
    except OSError:
        pass
    return set()


def pinnable() -> bool:
    """True on an x86-64 CPU with what the pinned code needs (:data:`NEEDS`)."""
    return platform.machine() in ("x86_64", "AMD64") and set(NEEDS) <= cpu_flags()


def pin() -> None:
    """Set :data:`PINS` in the environment where unset; too late once NumPy is loaded."""
    if "numpy" in sys.modules or not pinnable():
        return
    for name, value in PINS.items():
        os.environ.setdefault(name, value)


def _openblas_cores() -> list[str]:
    """The kernel set of every OpenBLAS copy loaded in this process (``gotoblas_corename``)."""
    try:
        with open("/proc/self/maps", encoding="ascii", errors="replace") as f:
            libs = sorted({line.split()[-1] for line in f
                           if "openblas" in line and line.rstrip().endswith(".so")})
    except OSError:
        return ["unknown"]
    cores = set()
    for lib in libs:
        try:
            name = ctypes.CDLL(lib).gotoblas_corename
        except (OSError, AttributeError):
            cores.add("unknown")
            continue
        name.restype = ctypes.c_char_p
        cores.add(name().decode())
    return sorted(cores) or ["unknown"]


def _describe(cores: str, simd: str, threads: str) -> str:
    """The one wording of :func:`state` and :func:`pinned`."""
    import numpy
    return f"OpenBLAS {cores}, NumPy {numpy.__version__} SIMD {simd}, {threads} BLAS thread(s)"


def state() -> str:
    """What this process computes with, e.g. ``OpenBLAS Haswell, NumPy 2.4.6 SIMD X86_V3, 1 BLAS
    thread(s)`` (loads NumPy, SciPy's LAPACK and Slycot, whose OpenBLAS copies it reads)."""
    import scipy.linalg  # noqa: F401  (each of the three brings its own OpenBLAS)
    import slycot  # noqa: F401
    from numpy._core._multiarray_umath import __cpu_features__ as features

    simd = [f for f in ("X86_V2", NUMPY_LEVEL, *NUMPY_ABOVE) if features.get(f)]
    return _describe("+".join(_openblas_cores()), simd[-1] if simd else platform.machine(),
                     os.environ.get("OPENBLAS_NUM_THREADS", "default"))


def pinned() -> str:
    """:func:`state` as it reads with every pin in effect."""
    return _describe(OPENBLAS_CORE, NUMPY_LEVEL, PINS["OPENBLAS_NUM_THREADS"])


def require() -> None:
    """Raise :class:`NumericsError` unless :func:`state` is :func:`pinned`.

    Raises
    ------
    NumericsError
        Names what differs and the variables that set it.
    """
    now, want = state(), pinned()
    if now == want:
        return
    if not pinnable():
        why = (f"this CPU ({platform.machine()}, flags without "
               f"{' '.join(sorted(set(NEEDS) - cpu_flags())) or 'nothing needed'}) cannot run "
               f"the pinned kernels")
    else:
        wrong = [k for k, v in PINS.items() if os.environ.get(k) not in (None, v)]
        why = ("set " + ", ".join(f"{k}={os.environ[k]!r} (pinned {PINS[k]!r})" for k in wrong)
               if wrong else "NumPy was loaded before codegen could pin it (import codegen "
               "first, or set " + " ".join(f"{k}={v!r}" for k, v in PINS.items()) + ")")
    raise NumericsError(f"floating point is '{now}', not the pinned '{want}': {why}")
