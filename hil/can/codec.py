"""Lean codecs of the DBC's frames for the bench's per-frame path.

cantools' general encoder and decoder cost more per frame than the whole rest of the lock-step
exchange. Every signal of our DBC is a little-endian (Intel) integer field, so a frame is one
64-bit little-endian integer and a signal with start bit ``s`` and ``n`` bits is::

    raw  = round((value − offset) / scale)                            (encode, as cantools does)
    word |= (raw mod 2ⁿ) << s
    raw  = (word >> s) mod 2ⁿ,  minus 2ⁿ when signed and ≥ 2ⁿ⁻¹       (decode)

The positions, widths, scales and ranges are read from the parsed DBC (the cantools
:class:`~cantools.database.can.Message`), so the codec is as generated from the DBC as cantools'
own; ``tests/hil/test_codec.py`` holds it to cantools' output bit for bit.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field


class CodecError(ValueError):
    """A value that does not fit its signal, or a signal the lean codec cannot handle."""


@dataclass(frozen=True)
class Field:
    """One integer signal of a frame: where it sits and how it scales."""

    frame: str
    name: str
    start: int
    length: int
    signed: bool
    scale: float
    offset: float
    minimum: float | None
    maximum: float | None
    mask: int = field(init=False)
    low: int = field(init=False)       # the raw range of the field
    high: int = field(init=False)

    def __post_init__(self) -> None:
        half = 1 << (self.length - 1)
        object.__setattr__(self, "mask", (1 << self.length) - 1)
        object.__setattr__(self, "low", -half if self.signed else 0)
        object.__setattr__(self, "high", half - 1 if self.signed else self.mask)

    @classmethod
    def from_signal(cls, frame: str, signal) -> Field:
        """From a cantools signal; CodecError unless a little-endian integer field."""
        where = f"{frame}.{signal.name}"
        if signal.byte_order != "little_endian":
            raise CodecError(f"{where}: big-endian signals are not supported by the lean codec")
        if signal.conversion.is_float or signal.is_multiplexer or signal.multiplexer_ids:
            raise CodecError(f"{where}: only plain integer signals are supported")
        return cls(frame, signal.name, signal.start, signal.length, signal.is_signed,
                   float(signal.scale), float(signal.offset), signal.minimum, signal.maximum)

    def bits(self, value: float, strict: bool = True) -> int:
        """The field's bits in the frame word for physical ``value``.

        ``strict``: the value must lie in the DBC's [minimum, maximum] (cantools' tolerance of
        1e-6 counts). Either way the raw count must fit the field.
        """
        if strict:
            slack = abs(self.scale) * 1e-6
            if (self.minimum is not None and value < self.minimum - slack) or \
                    (self.maximum is not None and value > self.maximum + slack):
                raise CodecError(f"{self.frame}.{self.name}: {value!r} is outside the DBC range "
                                 f"[{self.minimum}, {self.maximum}]")
        raw = round((value - self.offset) / self.scale)
        if not self.low <= raw <= self.high:
            raise CodecError(f"{self.frame}.{self.name}: {value!r} is {raw} counts, outside the "
                             f"{self.length}-bit field ({self.low}..{self.high})")
        return (raw & self.mask) << self.start

    def raw(self, word: int) -> int:
        """The raw count of this field in the frame word."""
        value = (word >> self.start) & self.mask
        if self.signed and value >> (self.length - 1):
            value -= 1 << self.length
        return value


class FrameCodec:
    """Encode and decode one DBC frame of little-endian integer signals."""

    def __init__(self, message) -> None:
        self.name = message.name
        self.frame_id = message.frame_id
        self.length = message.length
        self.fields = {s.name: Field.from_signal(message.name, s) for s in message.signals}

    def field(self, name: str) -> Field:
        try:
            return self.fields[name]
        except KeyError:
            raise CodecError(f"{self.name}: no signal {name!r}") from None

    def encode(self, values: Mapping[str, float], *, strict: bool = True) -> bytes:
        """The frame's bytes for physical ``values`` (signals not given are 0)."""
        word = 0
        for name, value in values.items():
            word |= self.field(name).bits(value, strict)
        return word.to_bytes(self.length, "little")

    def decode_raw(self, data: bytes | bytearray) -> dict[str, int]:
        """Every signal's raw count."""
        word = int.from_bytes(data, "little")
        return {name: f.raw(word) for name, f in self.fields.items()}
