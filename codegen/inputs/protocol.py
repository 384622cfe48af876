"""The CAN database as the controller sees it: raw scales and limits, checked against the vehicle.

The fixed-point tables take their input and output scales from the DBC (one raw count of
``SuspDefl`` is 1e-5 m, …), so the DBC and the vehicle file must agree: each sensor's full-scale
range equals its signal's [min, max], the sensor frame's GenMsgCycleTime equals the sample period,
and ``Force``'s range equals ±Fmax, an integer number of counts. A disagreement raises
:class:`ProtocolError` naming the vehicle field and the DBC frame.signal.
"""

from __future__ import annotations

import hashlib
import math
from dataclasses import dataclass
from pathlib import Path

import cantools

from codegen.inputs.vehicle import Vehicle

DEFAULT_DBC = Path(__file__).resolve().parents[2] / "firmware" / "protocol" / "suspension.dbc"
SENSOR_FRAME, FORCE_FRAME, FORCE_SIGNAL = "SensorFrame", "ForceCmd", "Force"


class ProtocolError(ValueError):
    """The DBC cannot be read or disagrees with the vehicle file; the message names both sides."""


@dataclass(frozen=True)
class Protocol:
    """Raw scales and limits of the controller's inputs and output, from the DBC."""

    path: Path
    sha256: str
    database: cantools.database.can.Database
    input_scale: tuple[float, float]   # SI per count of [SuspDefl, BodyAcc]
    input_limit_raw: int               # inputs are any value of their signed signal (2^(len−1))
    force_scale: float
    force_limit_raw: int


def _rel_equal(a: float, b: float) -> bool:
    return math.isclose(a, b, rel_tol=1e-9, abs_tol=0.0)


def load_protocol(vehicle: Vehicle, path: str | Path = DEFAULT_DBC) -> Protocol:
    """Read the DBC, check it against ``vehicle`` and return the controller's raw scales."""
    path = Path(path)
    try:
        data = path.read_bytes()
        db = cantools.database.load_string(data.decode("utf-8"), database_format="dbc")
    except (OSError, UnicodeDecodeError) as exc:
        raise ProtocolError(f"{path}: cannot read DBC: {exc}") from exc
    except Exception as exc:  # cantools raises its own parse errors with line information
        raise ProtocolError(f"{path}: DBC parse error: {exc}") from exc
    name = path.name
    vname = vehicle.path.name

    def message(frame: str):
        try:
            return db.get_message_by_name(frame)
        except KeyError:
            raise ProtocolError(f"{name}: frame {frame} is missing") from None

    def signal(frame: str, sig: str, field: str):
        try:
            return message(frame).get_signal_by_name(sig)
        except KeyError:
            raise ProtocolError(f"{vname}: {field} = {sig!r}: no signal {frame}.{sig} in "
                                f"{name}") from None

    def integer_signal(frame: str, s, field: str) -> None:
        if not s.is_signed or s.offset != 0 or s.length > 16 or s.conversion.is_float:
            raise ProtocolError(f"{name}: {frame}.{s.name}: must be a signed integer signal of "
                                f"at most 16 bits with offset 0 (the controller takes int16 "
                                f"counts), used by {vname} {field}")

    sensors = (
        (vehicle.deflection_sensor, "[sensors.suspension_deflection] full_scale_m"),
        (vehicle.acceleration_sensor, "[sensors.body_acceleration] full_scale_m_per_s2"),
    )
    scales = []
    limit_raw = 0
    for sensor, field in sensors:
        sig_field = field.split("]")[0] + "] dbc_signal"
        s = signal(SENSOR_FRAME, sensor.dbc_signal, sig_field)
        integer_signal(SENSOR_FRAME, s, sig_field)
        if not (_rel_equal(s.maximum, sensor.full_scale) and _rel_equal(s.minimum,
                                                                        -sensor.full_scale)):
            raise ProtocolError(f"{vname}: {field} = {sensor.full_scale:g} disagrees with {name} "
                                f"{SENSOR_FRAME}.{s.name} range [{s.minimum:g}, {s.maximum:g}]")
        scales.append(float(s.scale))
        limit_raw = max(limit_raw, 1 << (s.length - 1))

    cycle = message(SENSOR_FRAME).cycle_time
    period_ms = 1000.0 / vehicle.sample_rate_hz
    if cycle is None or not _rel_equal(float(cycle), period_ms):
        raise ProtocolError(f"{vname}: [firmware] sample_rate_hz = {vehicle.sample_rate_hz:g} "
                            f"(period {period_ms:g} ms) disagrees with {name} {SENSOR_FRAME} "
                            f"GenMsgCycleTime = {cycle} ms")

    f = signal(FORCE_FRAME, FORCE_SIGNAL, "[limits] max_force_N")
    integer_signal(FORCE_FRAME, f, "[limits] max_force_N")
    if not (_rel_equal(f.maximum, vehicle.f_max) and _rel_equal(f.minimum, -vehicle.f_max)):
        raise ProtocolError(f"{vname}: [limits] max_force_N = {vehicle.f_max:g} disagrees with "
                            f"{name} {FORCE_FRAME}.{FORCE_SIGNAL} range [{f.minimum:g}, "
                            f"{f.maximum:g}]")
    force_limit = vehicle.f_max / f.scale
    if abs(force_limit - round(force_limit)) > 1e-6 or round(force_limit) >= 1 << (f.length - 1):
        raise ProtocolError(f"{vname}: [limits] max_force_N = {vehicle.f_max:g} is not a whole "
                            f"number of {name} {FORCE_FRAME}.{FORCE_SIGNAL} counts "
                            f"({f.scale:g} N) within the signal")
    return Protocol(path, hashlib.sha256(data).hexdigest(), db, (scales[0], scales[1]),
                    limit_raw, float(f.scale), int(round(force_limit)))
