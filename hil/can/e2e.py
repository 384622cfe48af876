"""End-to-end protection of the bench's CAN frames: the Python twin of ``firmware/core/e2e.c``.

AUTOSAR E2E Profile 1, data-ID mode BOTH, E2E header at byte 0 (docs/architecture.md, "CAN
protocol"): byte 0 of every 8-byte frame is the CRC, the low nibble of byte 1 an alive counter that
runs 0..14 and wraps to 0. The CRC chains the AUTOSAR CRC library's ``Crc_CalculateCRC8`` (SAE
J1850: polynomial 0x1D, initial value 0xFF, XOR value 0xFF)::

    crc = Crc_CalculateCRC8([id & 0xFF], 0xFF, first=False)      # register starts at 0xFF ^ 0xFF
    crc = Crc_CalculateCRC8([id >> 8], crc, first=False)
    crc = Crc_CalculateCRC8(data[1:8], crc, first=False) ^ 0xFF

The receiver is ``E2E_P01Check``. Every check first raises MaxDeltaCounter by one (at most 14);
with ``delta = (counter - last_valid_counter) mod 15``::

    WRONG_CRC        CRC mismatch, length != 8, or counter 15 (nothing else changes)
    NO_NEW_DATA      check_no_data(): a period without a frame
    INITIAL          first good frame after reset()
    REPEATED         delta = 0
    OK               delta = 1                              (MaxDeltaCounter back to its init)
    OK_SOME_LOST     2 <= delta <= MaxDeltaCounter          (delta - 1 frames lost)
    WRONG_SEQUENCE   delta > MaxDeltaCounter                (re-bases only if SyncCounterInit > 0)
    SYNC             OK / OK_SOME_LOST while SyncCounterInit frames have not yet been continuous
                     after a wrong sequence or more than MaxNoNewOrRepeatedData no-new/repeated
"""

from __future__ import annotations

import enum
import functools
from dataclasses import dataclass

COUNTER_MODULUS = 15
MAX_COUNTER = 14
FRAME_LEN = 8
CRC8_POLY = 0x1D
CRC8_INITIAL_VALUE = 0xFF
CRC8_XOR_VALUE = 0xFF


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


def crc8_j1850(data: bytes | bytearray, start_value: int = CRC8_INITIAL_VALUE,
               first_call: bool = True) -> int:
    r"""``Crc_CalculateCRC8`` of the AUTOSAR CRC library (CRC-8 SAE J1850).

    .. math:: \mathrm{crc} = \Big(\big(r_0\, x^{8n} + d(x)\,x^8\big)
              \bmod (x^8 + x^4 + x^3 + x^2 + 1)\Big) \oplus \mathrm{0xFF}

    with :math:`r_0 = \mathrm{0xFF}` on the first call and ``start_value ^ 0xFF`` otherwise (so a
    previous result continues the CRC). MSB first, no reflection; ``b"123456789"`` gives ``0x4B``.
    """
    reg = CRC8_INITIAL_VALUE if first_call else (start_value ^ CRC8_XOR_VALUE) & 0xFF
    for byte in data:
        reg = _CRC8_TABLE[reg ^ byte]
    return reg ^ CRC8_XOR_VALUE


def _check_frame_args(can_id: int, data: bytes | bytearray) -> None:
    if not 0 <= can_id <= 0x7FF:
        raise ValueError(f"CAN id must be an 11-bit identifier 0..0x7FF, got {can_id:#x}")
    if len(data) != FRAME_LEN:
        raise ValueError(f"frame {can_id:#05x}: E2E frames have {FRAME_LEN} bytes, got {len(data)}")


@functools.cache
def _id_crc(can_id: int) -> int:
    """The chain's CRC over the id's two bytes (low, then high): the same for every frame."""
    crc = crc8_j1850(bytes((can_id & 0xFF,)), CRC8_XOR_VALUE, first_call=False)
    return crc8_j1850(bytes((can_id >> 8,)), crc, first_call=False)


def frame_crc(can_id: int, data: bytes | bytearray) -> int:
    """The Profile 1 CRC of an 8-byte frame (the module's chain; byte 0 is not read)."""
    _check_frame_args(can_id, data)
    return crc8_j1850(data[1:], _id_crc(can_id), first_call=False) ^ CRC8_XOR_VALUE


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
    SYNC = "SYNC"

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


def _count_up(value: int) -> int:
    return min(value + 1, MAX_COUNTER)


@dataclass
class E2EReceiver:
    """``E2E_P01Check`` state of one frame id (the configuration as in ``e2e_config_t``).

    ``lost``: LostData, the frames missing before the last accepted frame.
    """

    can_id: int
    max_delta_counter_init: int = 2
    max_no_new_or_repeated_data: int = MAX_COUNTER
    sync_counter_init: int = 1
    wait_for_first_data: bool = True
    last_valid_counter: int = 0
    max_delta_counter: int = 0
    lost: int = 0
    no_new_or_repeated: int = 0
    sync_counter: int = 0

    def __post_init__(self) -> None:
        for name in ("max_delta_counter_init", "max_no_new_or_repeated_data", "sync_counter_init"):
            if not 0 <= getattr(self, name) <= MAX_COUNTER:
                raise ValueError(f"E2EReceiver {name} must be 0..{MAX_COUNTER}, "
                                 f"got {getattr(self, name)}")

    def reset(self) -> None:
        """``E2E_P01CheckInit``: forget the reference counter; the next good frame is INITIAL."""
        self.wait_for_first_data, self.last_valid_counter, self.max_delta_counter = True, 0, 0
        self.lost = self.no_new_or_repeated = self.sync_counter = 0

    def check_no_data(self) -> E2EStatus:
        """A period without a frame (NewDataAvailable = FALSE)."""
        self.max_delta_counter = _count_up(self.max_delta_counter)
        self.no_new_or_repeated = _count_up(self.no_new_or_repeated)
        return E2EStatus.NO_NEW_DATA

    def _accept(self, counter: int, delta: int, ok: E2EStatus) -> E2EStatus:
        self.max_delta_counter, self.last_valid_counter = self.max_delta_counter_init, counter
        self.lost = delta - 1
        if self.no_new_or_repeated > self.max_no_new_or_repeated_data:
            self.sync_counter = self.sync_counter_init
        self.no_new_or_repeated = 0
        if self.sync_counter > 0:
            self.sync_counter -= 1
            return E2EStatus.SYNC
        return ok

    def check(self, data: bytes | bytearray) -> E2EStatus:
        """Classify one received frame and update the state (see the module table)."""
        self.max_delta_counter = _count_up(self.max_delta_counter)
        if len(data) != FRAME_LEN:
            return E2EStatus.WRONG_CRC
        counter = counter_of(data)
        if counter > MAX_COUNTER or data[0] != frame_crc(self.can_id, data):
            return E2EStatus.WRONG_CRC
        if self.wait_for_first_data:
            self.wait_for_first_data = False
            self.max_delta_counter, self.last_valid_counter = self.max_delta_counter_init, counter
            return E2EStatus.INITIAL
        delta = (counter - self.last_valid_counter) % COUNTER_MODULUS
        if delta == 0:
            self.no_new_or_repeated = _count_up(self.no_new_or_repeated)
            return E2EStatus.REPEATED
        if delta == 1:
            return self._accept(counter, delta, E2EStatus.OK)
        if delta <= self.max_delta_counter:
            return self._accept(counter, delta, E2EStatus.OK_SOME_LOST)
        self.no_new_or_repeated = 0
        self.sync_counter = self.sync_counter_init
        if self.sync_counter > 0:
            self.max_delta_counter, self.last_valid_counter = self.max_delta_counter_init, counter
        return E2EStatus.WRONG_SEQUENCE
