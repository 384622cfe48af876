"""A finished design kept on disk so that the test suite does not design the same car again.

``make test`` runs ``make regen-check`` (the whole back end on the vehicle file) before the
codegen tests, which need the same design of the same file. The CLI leaves it in
``<build-dir>/design-cache/<key>.pickle``; the key is the SHA-256 of the vehicle file, of every
source file of ``codegen`` and of the Python, NumPy, SciPy and Slycot versions, so any change to
what the design depends on misses the cache and the design runs again. The file is written
whole or not at all (``codegen.files``).
"""

from __future__ import annotations

import hashlib
import pickle
import platform
from importlib import metadata
from pathlib import Path

from codegen.files import write_bytes_atomic

CODEGEN = Path(__file__).resolve().parents[1]
FOLDER = "design-cache"


def key(vehicle_path: str | Path) -> str:
    """SHA-256 over the vehicle file, the codegen sources and the numerical libraries' versions."""
    h = hashlib.sha256(Path(vehicle_path).read_bytes())
    for path in sorted(CODEGEN.rglob("*.py")):
        h.update(str(path.relative_to(CODEGEN)).encode() + b"\0" + path.read_bytes())
    h.update(platform.python_version().encode())
    for dist in ("numpy", "scipy", "slycot"):
        try:
            h.update(f"{dist} {metadata.version(dist)}".encode())
        except metadata.PackageNotFoundError:
            h.update(f"{dist} absent".encode())
    return h.hexdigest()


def path(build_dir: str | Path, vehicle_path: str | Path) -> Path:
    """Where the design of ``vehicle_path`` is kept under ``build_dir``."""
    return Path(build_dir) / FOLDER / f"{key(vehicle_path)}.pickle"


def save(build_dir: str | Path, vehicle_path: str | Path, design) -> Path:
    """Keep ``design`` (a ``DesignResult`` of ``vehicle_path``); older keys are removed."""
    target = path(build_dir, vehicle_path)
    target.parent.mkdir(parents=True, exist_ok=True)
    for old in target.parent.glob("*.pickle"):
        if old != target:
            old.unlink(missing_ok=True)
    return write_bytes_atomic(target, pickle.dumps(design, protocol=pickle.HIGHEST_PROTOCOL))


def load(build_dir: str | Path, vehicle_path: str | Path):
    """The kept design of ``vehicle_path`` for today's sources, or None."""
    try:
        data = path(build_dir, vehicle_path).read_bytes()
    except OSError:
        return None
    return pickle.loads(data)
