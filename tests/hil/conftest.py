"""Shared bench-test fixtures: the paper vehicle and a design.json of small test controllers.

The test controllers are sky-hook dampers on a leaky integral of the measured body acceleration
(body-velocity estimate v̂) plus a deflection term, so every path of the discrete form is used::

    u = −c_sky v̂ − k_d y_defl,     v̂⁺ = λ v̂ + T y_acc,    λ = e^{−2π f_leak T}

They let the bench tests run without the codegen design (``make design-json``) and keep them about
the bench, not about any particular H∞ result. The ``fixed`` tables are quantised from ``c1`` by the
codegen quantiser, as the real pipeline does.
"""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from codegen.inputs.vehicle import load_vehicle


@pytest.fixture(scope="session")
def vehicle():
    return load_vehicle()


def skyhook(dt: float, c_sky: float, k_defl: float, f_leak: float = 0.3) -> dict:
    """Discrete form (docs/architecture.md) of the module docstring's sky-hook damper."""
    lam = math.exp(-2 * math.pi * f_leak * dt)
    return {"A": [[lam]], "B": [[0.0, dt]], "C": [[-c_sky]], "D": [[-k_defl, 0.0]], "E": [[0.0]],
            "description": f"test sky-hook c_sky={c_sky} k_defl={k_defl}"}


def fixture_design(vehicle) -> dict:
    from codegen.analysis.discretize import DiscreteController
    from codegen.implement.quantize import quantize

    dt = vehicle.dt
    controllers = {
        "c1": skyhook(dt, 2500.0, 3000.0),
        "c2": skyhook(dt, 1500.0, 0.0),
        "lqg": skyhook(dt, 2000.0, 1000.0, f_leak=0.5),
        "passive": {"A": [], "B": [], "C": [], "D": [[0, 0]], "E": [], "description": "u = 0"},
    }
    c1 = controllers["c1"]
    dc = DiscreteController("c1", *(np.array(c1[k], float) for k in "ABCDE"), dt)
    tables = quantize(dc, (1e-5, 0.002), 0.1, int(round(vehicle.f_max / 0.1))).tables
    return {"schema": 1, "vehicle_sha256": vehicle.sha256, "dt_s": dt,
            "force_limit_N": vehicle.f_max, "inputs": ["susp_defl_m", "body_acc_m_s2"],
            "controllers": controllers, "fixed": tables.to_json()}


@pytest.fixture(scope="session")
def design_path(tmp_path_factory, vehicle):
    path = tmp_path_factory.mktemp("design") / "design.json"
    path.write_text(json.dumps(fixture_design(vehicle)))
    return path


@pytest.fixture(scope="session")
def design(vehicle, design_path):
    from hil.sim.controllers import load_design

    return load_design(vehicle, design_path)


# ---- bus tests (@pytest.mark.bus): a SocketCAN interface and the firmware binary ----------------
# `make test-hil` runs them inside one VM with HIL_REQUIRE_BUS=1, where a missing bus or binary is a
# failure; elsewhere (a host without vcan) they are skipped with the reason.


def _bus_unavailable(reason: str):
    import os

    if os.environ.get("HIL_REQUIRE_BUS") == "1":
        pytest.fail(reason)
    pytest.skip(f"{reason}; `make test-hil` runs the bus tests in a VM")


@pytest.fixture(scope="session")
def can_iface() -> str:
    """The interface the bus tests use: $HIL_BUS_IFACE or vcan0, which must exist and be up."""
    import os

    from hil.can.interface import can_interfaces

    name = os.environ.get("HIL_BUS_IFACE", "vcan0")
    if not can_interfaces().get(name):
        _bus_unavailable(f"CAN interface {name} is not up here")
    return name


@pytest.fixture(scope="session")
def real_design(vehicle):
    """The design the firmware's tables came from: $HIL_DESIGN or build/codegen/design.json."""
    import os

    from hil.sim.controllers import DEFAULT_DESIGN, DesignError, load_design

    try:
        return load_design(vehicle, os.environ.get("HIL_DESIGN", DEFAULT_DESIGN))
    except DesignError as exc:
        pytest.fail(f"{exc}")


@pytest.fixture(scope="session")
def ecu_binary():
    """The firmware executable: $HIL_ECU_BINARY or build/firmware/suspension-ecu."""
    import os
    from pathlib import Path

    from hil.can.ecu_process import DEFAULT_BINARY

    path = Path(os.environ.get("HIL_ECU_BINARY", DEFAULT_BINARY))
    if not (path.is_file() and os.access(path, os.X_OK)):
        _bus_unavailable(f"firmware binary {path} is missing; `make firmware`")
    return path


def pytest_collection_modifyitems(config, items):
    """The VM's bus session collects only ``test_bus_*.py`` (hil/hil.mk: every other file's imports
    cost minutes there) and the host session deselects ``bus``: a bus test elsewhere would run in
    neither, so it is an error."""
    stray = [item.nodeid for item in items if item.get_closest_marker("bus")
             and not item.path.name.startswith("test_bus_")]
    if stray:
        raise pytest.UsageError("bus tests outside tests/hil/test_bus_*.py run in no session: "
                                + ", ".join(stray))
