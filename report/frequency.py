"""Amplitude–frequency responses from road height to suspension deflection and to body
acceleration, of the sampled closed loop the firmware runs (the paper's Fig. 16).

The loop is ``codegen.analysis.discretize.discrete_closed_loop`` of the ZOH plant and a design.json
controller, w → z with states s. The road height is the plant's road state s_5 = z_r, driven by
the road noise w_r like every output, so the response to the road height itself is the ratio

    H_q(e^{jωT}) = (C_q (e^{jωT} I − A)⁻¹ B_r + D_qr) / (e_5ᵀ (e^{jωT} I − A)⁻¹ B_r)

(|H| in m/m for the deflection, (m/s²)/m for body acceleration).
"""

from __future__ import annotations

import numpy as np

from codegen.analysis import discretize as dz
from codegen.inputs.vehicle import Vehicle
from codegen.model.quarter_car import quarter_car

ROAD_STATE = 4        # z_r in the plant state [zs−zu, żs, zu−zr, żu, zr]
MAX_HZ = 25.0         # the paper's Fig. 16 range


def discrete_controller(name: str, entry: dict, dt: float) -> dz.DiscreteController:
    """A design.json controller entry as a ``DiscreteController`` (passive: no states)."""
    mats = {k: np.array(entry[k], dtype=float) for k in "ABCDE"}
    nx = mats["A"].shape[0] if mats["A"].size else 0
    for k, shape in (("A", (nx, nx)), ("B", (nx, 2)), ("C", (1, nx)), ("E", (nx, 1))):
        mats[k] = mats[k].reshape(shape)
    return dz.DiscreteController(name, mats["A"], mats["B"], mats["C"], mats["D"].reshape(1, 2),
                                 mats["E"], dt)


def road_responses(vehicle: Vehicle, controller: dz.DiscreteController, freq_hz: np.ndarray
                   ) -> dict[str, np.ndarray]:
    """|H| of road height → deflection (m/m) and → body acceleration ((m/s²)/m) at ``freq_hz``.

    The plant is the vehicle's at its design road (the road filter cancels in the ratio).
    """
    plant = quarter_car(vehicle, vehicle.design_class, vehicle.design_speed)
    loop = dz.discrete_closed_loop(dz.plant_zoh(plant, vehicle.dt), controller)
    n = loop.A.shape[0]
    z = np.exp(1j * 2 * np.pi * np.asarray(freq_hz, float) * vehicle.dt)
    # one solve per frequency, all frequencies at once: (z_k I − A) X_k = B_r
    lhs = z[:, None, None] * np.eye(n)[None] - loop.A[None]
    x = np.linalg.solve(lhs, np.broadcast_to(loop.B[:, :1], (z.size, n, 1)))[..., 0]
    road = x[:, ROAD_STATE]
    out = x @ loop.C.T + loop.D[:, 0][None, :]
    return {"susp_defl": np.abs(out[:, 1] * vehicle.s_max / road),
            "body_acc": np.abs(out[:, 0] / road)}
