"""End-to-end protection of the bench's CAN frames: the Python twin of ``firmware/core/e2e.c``.

AUTOSAR E2E Profile 1 in data-ID mode BOTH (docs/architecture.md, "CAN protocol"): byte 0 of every
8-byte frame is a CRC-8 SAE J1850 over ``[id & 0xFF, id >> 8, byte1, ..., byte7]`` and the low
nibble of byte 1 is an alive counter that runs 0..14 and wraps to 0.

The receiver classifies each frame by ``delta = (counter - last_counter) mod 15``::

    WRONG_CRC        CRC mismatch or length != 8           (receiver state untouched)
    INITIAL          first good frame after reset()
    REPEATED         delta = 0
    OK               delta = 1
    OK_SOME_LOST     2 <= delta <= 3                        (delta - 1 frames lost)
    WRONG_SEQUENCE   delta > 3, or a counter of 15          (re-synchronises on the new counter)
    NO_NEW_DATA      nothing received in a period           (reported by the caller, not by check)
"""

from __future__ import annotations

import enum
from dataclasses import dataclass

COUNTER_MODULUS = 15
MAX_DELTA_COUNTER = 3
FRAME_LEN = 8
CRC8_POLY = 0x1D
CRC8_INIT = 0xFF
CRC8_XOR_OUT = 0xFF


def _crc8_table() -> tuple[int, ...]:
    """Byte-wise table of the MSB-first CRC-8 with polynomial 0x1D (x^8 + x^4 + x^3 + x^2 + 1)."""
    table = []
    for byte in range(256):
        reg = byte
        for _ in range(8):
            reg = ((reg << 1) ^ CRC8_POLY) & 0xFF if reg & 0x80 else (reg << 1) & 0xFF
        table.append(reg)
    return tuple(table)


_CRC8_TABLE = _crc8_table()


def crc8_j1850(data: bytes | bytearray) -> int:
    r"""CRC-8 SAE J1850 of ``data``.

    .. math:: \mathrm{crc} = \Big(\big(\mathrm{0xFF}\cdot x^{8n} + d(x)\,x^8\big)
              \bmod (x^8 + x^4 + x^3 + x^2 + 1)\Big) \oplus \mathrm{0xFF}

    MSB first, no reflection; the check value of ``b"123456789"`` is ``0x4B``.
    """
    reg = CRC8_INIT
    for byte in data:
        reg = _CRC8_TABLE[reg ^ byte]
    return reg ^ CRC8_XOR_OUT


def _check_frame_args(can_id: int, data: bytes | bytearray) -> None:
    if not 0 <= can_id <= 0x7FF:
        raise ValueError(f"CAN id must be an 11-bit identifier 0..0x7FF, got {can_id:#x}")
    if len(data) != FRAME_LEN:
        raise ValueError(f"frame {can_id:#05x}: E2E frames have {FRAME_LEN} bytes, got {len(data)}")


def frame_crc(can_id: int, data: bytes | bytearray) -> int:
    """The E2E CRC of an 8-byte frame: ``crc8_j1850([id & 0xFF, id >> 8, data[1..7]])``."""
    _check_frame_args(can_id, data)
    return crc8_j1850(bytes((can_id & 0xFF, can_id >> 8)) + bytes(data[1:]))


def counter_of(data: bytes | bytearray) -> int:
    """The alive counter: the low nibble of byte 1."""
    return data[1] & 0x0F


def protect(can_id: int, data: bytes | bytearray, counter: int) -> bytes:
    """Return ``data`` with ``counter`` in the low nibble of byte 1 and the CRC in byte 0.

    The high nibble of byte 1 and bytes 2..7 are kept as given.
    """
    _check_frame_args(can_id, data)
    if not 0 <= counter < COUNTER_MODULUS:
        raise ValueError(f"frame {can_id:#05x}: alive counter must be 0..14, got {counter}")
    frame = bytearray(data)
    frame[1] = (frame[1] & 0xF0) | counter
    frame[0] = frame_crc(can_id, frame)
    return bytes(frame)


class E2EStatus(enum.Enum):
    """Receiver status of one frame (or of one period without a frame), as in e2e.h."""

    OK = "OK"
    OK_SOME_LOST = "OK_SOME_LOST"
    WRONG_SEQUENCE = "WRONG_SEQUENCE"
    REPEATED = "REPEATED"
    WRONG_CRC = "WRONG_CRC"
    NO_NEW_DATA = "NO_NEW_DATA"
    INITIAL = "INITIAL"

    @property
    def accepted(self) -> bool:
        """True when the frame's data may be used."""
        return self in (E2EStatus.OK, E2EStatus.OK_SOME_LOST, E2EStatus.INITIAL)


@dataclass
class E2ESender:
    """Alive counter of one transmitted frame id; :meth:`protect` stamps and advances it."""

    can_id: int
    counter: int = 0

    def protect(self, data: bytes | bytearray) -> bytes:
        """Stamp ``data`` with the next counter and its CRC, then advance the counter mod 15."""
        frame = protect(self.can_id, data, self.counter)
        self.counter = (self.counter + 1) % COUNTER_MODULUS
        return frame


@dataclass
class E2EReceiver:
    """Receiver state of one frame id; ``lost``: frames the last check found missing."""

    can_id: int
    synced: bool = False
    last_counter: int = 0
    lost: int = 0

    def reset(self) -> None:
        """Forget the reference counter: the next good frame is ``INITIAL``."""
        self.synced = False
        self.last_counter = 0
        self.lost = 0

    def check(self, data: bytes | bytearray) -> E2EStatus:
        """Classify one received frame and update the reference counter (see the module table)."""
        self.lost = 0
        if len(data) != FRAME_LEN or data[0] != frame_crc(self.can_id, data):
            return E2EStatus.WRONG_CRC
        counter = counter_of(data)
        if counter >= COUNTER_MODULUS:
            return E2EStatus.WRONG_SEQUENCE
        if not self.synced:
            self.synced, self.last_counter = True, counter
            return E2EStatus.INITIAL
        delta = (counter - self.last_counter) % COUNTER_MODULUS
        self.last_counter = counter
        if delta == 0:
            return E2EStatus.REPEATED
        if delta == 1:
            return E2EStatus.OK
        if delta <= MAX_DELTA_COUNTER:
            self.lost = delta - 1
            return E2EStatus.OK_SOME_LOST
        return E2EStatus.WRONG_SEQUENCE
