"""The CAN database, read here and nowhere else: frames, raw scales and limits, status constants.

Every part that needs the DBC (codegen, the bench, the test tools) goes through this module, so
the file is parsed and checked in one place and a bad DBC gets one kind of error,
:class:`ProtocolError`, naming the file and the frame or signal at fault.

:func:`load_database` checks what every user relies on: the three frames with the signals the
bench and the firmware use, 8 bytes each (the E2E CRC covers bytes 1..7), the ``EcuMode`` value
table (the ECU modes) and the ``FaultBits`` attribute of ``FaultFlags`` (the name of each bit).

:func:`load_protocol` adds the controller's view, checked against the vehicle file. The fixed-point
tables take their input and output scales from the DBC (one raw count of ``SuspDefl`` is 1e-5 m,
…), so the DBC and the vehicle file must agree: each sensor's full-scale range equals its signal's
[min, max], the sensor frame's GenMsgCycleTime equals the sample period, and ``Force``'s range
equals ±Fmax, an integer number of counts. The status period in control steps is EcuStatus's
GenMsgCycleTime over SensorFrame's, a whole number. A disagreement raises :class:`ProtocolError`
naming the vehicle field and the DBC frame.signal.
"""

from __future__ import annotations

import functools
import hashlib
import math
import re
from dataclasses import dataclass
from pathlib import Path

import cantools

from codegen.inputs.vehicle import Vehicle

DEFAULT_DBC = Path(__file__).resolve().parents[2] / "firmware" / "protocol" / "suspension.dbc"
SENSOR_FRAME, FORCE_FRAME, STATUS_FRAME = "SensorFrame", "ForceCmd", "EcuStatus"
FORCE_SIGNAL, MODE_SIGNAL, FAULT_SIGNAL = "Force", "EcuMode", "FaultFlags"
TABLE_SIGNAL = "ActiveTable"
FRAME_BYTES = 8
# Frame -> the signals the firmware and the bench rely on.
FRAME_SIGNALS = {
    SENSOR_FRAME: ("SensorCRC", "SensorCounter", "SuspDefl", "BodyAcc"),
    FORCE_FRAME: ("ForceCRC", "ForceCounter", "SensorCounterEcho", FORCE_SIGNAL),
    STATUS_FRAME: ("StatusCRC", "StatusCounter", MODE_SIGNAL, FAULT_SIGNAL, "RejectedFrames",
                   "MissedFrames", "Overruns", TABLE_SIGNAL),
}
FAULT_ATTRIBUTE = "FaultBits"   # signal attribute of FaultFlags: bit names in bit order
_C_NAME = re.compile(r"[A-Z][A-Z0-9_]*\Z")   # mode and fault names become C macro suffixes


class ProtocolError(ValueError):
    """The DBC cannot be read, lacks what its users need or disagrees with the vehicle file; the
    message names the file and the frame, signal or field at fault."""


@dataclass(frozen=True)
class Frame:
    """One frame's identity and timing as the firmware needs them."""

    name: str
    frame_id: int
    length: int
    cycle_ms: int


@dataclass(frozen=True)
class Protocol:
    """Raw scales and limits of the controller's inputs and output and the protocol constants,
    from the DBC."""

    path: Path
    sha256: str
    database: cantools.database.can.Database
    input_scale: tuple[float, float]   # SI per count of [SuspDefl, BodyAcc]
    input_limit_raw: int               # inputs are any value of their signed signal (2^(len−1))
    force_scale: float
    force_limit_raw: int
    frames: tuple[Frame, ...]          # SensorFrame, ForceCmd, EcuStatus
    status_period_steps: int           # control steps between EcuStatus frames
    modes: dict[int, str]              # EcuMode value -> name
    fault_bits: dict[int, str]         # FaultFlags bit number -> name
    table_slots: int = 1               # controller tables EcuStatus.ActiveTable can name


@functools.lru_cache(maxsize=8)
def _parse(text: str) -> cantools.database.can.Database:
    return cantools.database.load_string(text, database_format="dbc")


def _read(path: Path) -> tuple[bytes, cantools.database.can.Database]:
    """The DBC's bytes and its parsed database (parsed once per content)."""
    try:
        data = path.read_bytes()
        text = data.decode("utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise ProtocolError(f"{path}: cannot read DBC: {exc}") from exc
    try:
        db = _parse(text)
    except Exception as exc:  # cantools raises its own parse errors with line information
        raise ProtocolError(f"{path}: DBC parse error: {exc}") from exc
    _check_contents(path, db)
    return data, db


def _check_contents(path: Path, db) -> None:
    """What every user relies on: the frames, their signals and length, mode and fault names."""
    for name, signals in FRAME_SIGNALS.items():
        try:
            message = db.get_message_by_name(name)
        except KeyError:
            raise ProtocolError(f"{path.name}: frame {name} is missing") from None
        if message.length != FRAME_BYTES or message.is_extended_frame:
            raise ProtocolError(f"{path.name}: frame {name} must be a standard-id frame of "
                                f"{FRAME_BYTES} bytes, is {message.length} bytes"
                                f"{' extended' if message.is_extended_frame else ''}")
        have = {s.name for s in message.signals}
        for signal in signals:
            if signal not in have:
                raise ProtocolError(f"{path.name}: frame {name} has no signal {signal}")
    ecu_modes(db, path)
    fault_bits(db, path)


def _check_names(where: str, what: str, names: dict[int, str]) -> None:
    for value, name in names.items():
        if not _C_NAME.match(name):
            raise ProtocolError(f"{where}: {what} {value}: name {name!r} must be upper case "
                                f"letters, digits and _ (it becomes a C constant)")
    if len(set(names.values())) != len(names):
        raise ProtocolError(f"{where}: {what} names must be unique")


def _status_signal(db, signal: str):
    return db.get_message_by_name(STATUS_FRAME).get_signal_by_name(signal)


def load_database(path: str | Path = DEFAULT_DBC) -> cantools.database.can.Database:
    """The parsed DBC, checked for the frames, signals, mode and fault names its users need.

    Raises
    ------
    ProtocolError
        The file is missing or unreadable, or lacks a frame, signal, mode or fault name.
    """
    return _read(Path(path))[1]


def ecu_modes(db, path: Path | None = None) -> dict[int, str]:
    """EcuMode value -> name, from the signal's value table (``VAL_``); every value fits."""
    where = f"{path.name if path else 'DBC'}: {STATUS_FRAME}.{MODE_SIGNAL}"
    sig = _status_signal(db, MODE_SIGNAL)
    if not sig.choices:
        raise ProtocolError(f"{where}: needs a value table (VAL_ line) naming the modes")
    modes = {int(v): str(n) for v, n in sig.choices.items()}
    _check_names(where, "value", modes)
    for value, name in modes.items():
        if not 0 <= value < 1 << sig.length:
            raise ProtocolError(f"{where} value {value} ({name}) does not fit {sig.length} bits")
    return dict(sorted(modes.items()))


def fault_bits(db, path: Path | None = None) -> dict[int, str]:
    """FaultFlags bit number b -> name: the b-th word of the signal's ``FaultBits`` attribute
    (``-`` leaves bit b unused).

    An attribute, not a value table: decoders (``cantools decode``, candump viewers) then show the
    flags as the number they are, not a name for one-bit values and a number for the others.
    """
    where = f"{path.name if path else 'DBC'}: {STATUS_FRAME}.{FAULT_SIGNAL}"
    sig = _status_signal(db, FAULT_SIGNAL)
    attribute = sig.dbc.attributes.get(FAULT_ATTRIBUTE) if sig.dbc is not None else None
    words = str(attribute.value).split() if attribute is not None else []
    if not words:
        raise ProtocolError(f"{where}: needs a {FAULT_ATTRIBUTE} attribute (BA_ line) naming "
                            f"bit 0, 1, ... in order")
    if len(words) > sig.length:
        raise ProtocolError(f"{where}: {FAULT_ATTRIBUTE} names {len(words)} bits, the signal "
                            f"has {sig.length}")
    bits = {bit: word for bit, word in enumerate(words) if word != "-"}
    _check_names(where, f"{FAULT_ATTRIBUTE} bit", bits)
    return bits


def _rel_equal(a: float, b: float) -> bool:
    return math.isclose(a, b, rel_tol=1e-9, abs_tol=0.0)


def load_protocol(vehicle: Vehicle, path: str | Path = DEFAULT_DBC) -> Protocol:
    """Read the DBC, check it against ``vehicle`` and return the controller's raw scales and
    the protocol constants the firmware is built with."""
    path = Path(path)
    data, db = _read(path)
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
    frames = tuple(Frame(m.name, m.frame_id, m.length, int(m.cycle_time or 0))
                   for m in map(message, FRAME_SIGNALS))
    status = message(STATUS_FRAME).cycle_time
    if not status or status % cycle:
        raise ProtocolError(f"{name}: {STATUS_FRAME} GenMsgCycleTime = {status or 0} ms must be "
                            f"a positive whole multiple of {SENSOR_FRAME}'s {cycle} ms")
    return Protocol(path, hashlib.sha256(data).hexdigest(), db, (scales[0], scales[1]),
                    limit_raw, float(f.scale), int(round(force_limit)), frames,
                    int(status // cycle), ecu_modes(db, path), fault_bits(db, path),
                    1 << _status_signal(db, TABLE_SIGNAL).length)
