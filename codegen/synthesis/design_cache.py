"""The back end's finished result kept on disk, so that unchanged inputs are not designed again.

A design takes about a minute of both cores; ``make regen``, ``make regen-check``, ``make demo``
and the codegen tests all need the same one of the same files. The CLI keeps the whole result
(design, bands, quantised tables, proofs, golden comparisons: everything before emission) in
``<build-dir>/design-cache/<key>.pickle`` and takes it from there when the key matches. The key is
the SHA-256 of the vehicle file and the DBC (path and bytes), the firmware controller, every
source file of ``codegen``, the Python, NumPy, SciPy and Slycot versions, the machine and the
floating point it runs (``codegen.numerics.state``: BLAS kernels, SIMD level, BLAS threads): any
change to what the result depends on misses, and the design runs again
(``python -m codegen --fresh`` ignores the kept one). The file is written whole or not at all
(``codegen.files``); one that does not load is a miss.
"""

from __future__ import annotations

import hashlib
import pickle
import platform
from importlib import metadata
from pathlib import Path

from codegen import numerics
from codegen.files import write_bytes_atomic

CODEGEN = Path(__file__).resolve().parents[1]
FOLDER = "design-cache"


def key(vehicle_path: str | Path, dbc_path: str | Path, controller: str) -> str:
    """SHA-256 over the inputs of one back-end run (module docstring)."""
    h = hashlib.sha256()
    for name in (vehicle_path, dbc_path):
        file = Path(name).resolve()
        h.update(str(file).encode() + b"\0" + file.read_bytes() + b"\0")
    h.update(controller.encode() + b"\0")
    for path in sorted(CODEGEN.rglob("*.py")):
        h.update(str(path.relative_to(CODEGEN)).encode() + b"\0" + path.read_bytes())
    h.update(f"{platform.python_version()} {platform.machine()} {numerics.state()}".encode())
    for dist in ("numpy", "scipy", "slycot"):
        try:
            h.update(f"{dist} {metadata.version(dist)}".encode())
        except metadata.PackageNotFoundError:
            h.update(f"{dist} absent".encode())
    return h.hexdigest()


def path(build_dir: str | Path, vehicle_path: str | Path, dbc_path: str | Path,
         controller: str) -> Path:
    """Where the result for these inputs is kept under ``build_dir``."""
    return Path(build_dir) / FOLDER / f"{key(vehicle_path, dbc_path, controller)}.pickle"


def save(build_dir: str | Path, vehicle_path: str | Path, dbc_path: str | Path, controller: str,
         result) -> Path:
    """Keep ``result`` (a ``codegen.pipeline.Result`` of these inputs); older keys are removed."""
    target = path(build_dir, vehicle_path, dbc_path, controller)
    target.parent.mkdir(parents=True, exist_ok=True)
    for old in target.parent.glob("*.pickle"):
        if old != target:
            old.unlink(missing_ok=True)
    return write_bytes_atomic(target, pickle.dumps(result, protocol=pickle.HIGHEST_PROTOCOL))


def load(build_dir: str | Path, vehicle_path: str | Path, dbc_path: str | Path,
         controller: str):
    """The kept result for these inputs and today's sources, or None."""
    try:
        data = path(build_dir, vehicle_path, dbc_path, controller).read_bytes()
        return pickle.loads(data)
    except (OSError, EOFError, pickle.UnpicklingError, AttributeError, ImportError, TypeError):
        return None
