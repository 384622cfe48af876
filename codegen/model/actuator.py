"""The force path of the real car: a first-order actuator and a transport delay.

The quarter car (``codegen.model.quarter_car``) takes the applied force ``fa`` as its input. Here
the input becomes the commanded force ``u`` and the actuator sits in between::

    ḟa = ωa (u_d − fa),    ωa = 2π bandwidth_hz          (first-order lag, state fa)
    u_d(t) = u(t − τ)                                      (transport delay: CAN plus compute)

so every row that saw ``fa`` directly (body acceleration, wheel, accelerometer) now sees the
state ``fa``, and the accelerometer has no force feed-through any more (``Dyu = 0``). The force
output ``z4 = u / Fmax`` stays on the command: the command is what the firmware clamps at Fmax,
and it keeps ``D12`` of the generalised plant full rank.

Two forms of the delay: the design works on a continuous plant with a first-order Padé
approximation ``e^{−sτ} ≈ (1 − sτ/2)/(1 + sτ/2)`` (:func:`with_pade_delay`); every check of a
design uses the exact delay of whole samples in the sampled loop
(``codegen.analysis.discretize.with_sample_delay``).
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from codegen.model.quarter_car import Plant


def _force_columns(plant: Plant) -> np.ndarray:
    """How the applied force enters every state (``Bu``)."""
    return np.asarray(plant.Bu, float).reshape(plant.nx, 1)


def with_actuator_lag(plant: Plant, bandwidth_hz: float) -> Plant:
    """The plant driven through ``ḟa = ωa (u − fa)``: one state more (``fa``, last).

    ``bandwidth_hz`` inf returns the plant unchanged.

    Returns
    -------
    Plant
        ``A' = [[A, Bu], [0, −ωa]]``, ``Bu' = [0; ωa]``, ``Cy' = [Cy, Dyu]``, ``Dyu' = 0``,
        ``Cz' = [Cz, Dzu_acc]`` (body acceleration sees fa; the force row stays on u).
    """
    if math.isinf(bandwidth_hz):
        return plant
    if not bandwidth_hz > 0:
        raise ValueError(f"with_actuator_lag: bandwidth_hz must be > 0, got {bandwidth_hz!r}")
    wa = 2 * math.pi * bandwidth_hz
    n, bu = plant.nx, _force_columns(plant)
    A = np.block([[plant.A, bu], [np.zeros((1, n)), np.array([[-wa]])]])
    Bw = np.vstack([plant.Bw, np.zeros((1, plant.Bw.shape[1]))])
    Bu = np.vstack([np.zeros((n, 1)), [[wa]]])
    Cy = np.hstack([plant.Cy, plant.Dyu])
    # every z row except the force sees the applied force fa; the force row keeps the command
    dz_state = plant.Dzu.copy()
    dz_state[-1] = 0.0
    Cz = np.hstack([plant.Cz, dz_state])
    Dzu = np.zeros_like(plant.Dzu)
    Dzu[-1] = plant.Dzu[-1]
    return dataclasses.replace(plant, A=A, Bw=Bw, Bu=Bu, Cy=Cy, Dyu=np.zeros_like(plant.Dyu),
                               Cz=Cz, Dzu=Dzu)


def with_pade_delay(plant: Plant, delay_s: float) -> Plant:
    """The plant behind ``e^{−sτ}`` in first-order Padé form (one state more, last).

    ``(1 − sτ/2)/(1 + sτ/2) = −1 + 2/(1 + sτ/2)``: ``q̇ = (2/τ)(u − q)``, ``u_d = 2q − u``.
    ``delay_s`` 0 returns the plant unchanged. The force output row stays on the command.
    """
    if delay_s == 0:
        return plant
    if not delay_s > 0:
        raise ValueError(f"with_pade_delay: delay_s must be >= 0, got {delay_s!r}")
    p = 2.0 / delay_s
    n, bu = plant.nx, _force_columns(plant)
    A = np.block([[plant.A, 2 * bu], [np.zeros((1, n)), np.array([[-p]])]])
    Bw = np.vstack([plant.Bw, np.zeros((1, plant.Bw.shape[1]))])
    Bu = np.vstack([-bu, [[p]]])
    Cy = np.hstack([plant.Cy, 2 * plant.Dyu])
    Dyu = -plant.Dyu
    force_row = np.zeros_like(plant.Dzu)
    force_row[-1] = plant.Dzu[-1]
    seen = plant.Dzu - force_row                  # rows that see the delayed force
    Cz = np.hstack([plant.Cz, 2 * seen])
    Dzu = force_row - seen
    return dataclasses.replace(plant, A=A, Bw=Bw, Bu=Bu, Cy=Cy, Dyu=Dyu, Cz=Cz, Dzu=Dzu)


def design_delay_s(delay_samples: int, dt: float) -> float:
    """The delay the continuous design models: the transport delay plus half a sample for the
    zero-order hold of the command (its average delay)."""
    return (delay_samples + 0.5) * dt


def actuated_plant(plant: Plant, bandwidth_hz: float, delay_samples: int, dt: float) -> Plant:
    """The design plant: delay (Padé), then the actuator lag, then the car (module docstring)."""
    return with_pade_delay(with_actuator_lag(plant, bandwidth_hz),
                           design_delay_s(delay_samples, dt))
