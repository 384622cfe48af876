"""hil.can.e2e: CRC-8 SAE J1850 and the Profile 1 receiver, against published vectors and C."""

from __future__ import annotations

import ctypes
import random
import re
import subprocess
from pathlib import Path

import pytest

from hil.can.e2e import (
    COUNTER_MODULUS,
    E2EReceiver,
    E2ESender,
    E2EStatus,
    counter_of,
    crc8_j1850,
    frame_crc,
    protect,
)

REPO = Path(__file__).resolve().parents[2]
CORE = REPO / "firmware" / "core"

# AUTOSAR SWS CRC Library, CRC8 (SAE J1850) check table, plus the catalogue check value.
AUTOSAR_VECTORS = [
    ("00000000", 0x59),
    ("F20183", 0x37),
    ("0FAA0055", 0x79),
    ("00FF5511", 0xB8),
    ("332255AABBCCDDEEFF", 0xCB),
    ("926B55", 0x8C),
    ("FFFFFFFF", 0x74),
]


def bitwise_crc8(data: bytes) -> int:
    """Reference CRC-8 (poly 0x1D, init 0xFF, xorout 0xFF) one bit at a time, as the standard
    describes it: shift each message bit into the register MSB first."""
    reg = 0xFF
    for byte in data:
        for i in range(7, -1, -1):
            top = (reg >> 7) ^ (byte >> i & 1)
            reg = (reg << 1) & 0xFF
            if top:
                reg ^= 0x1D
    return reg ^ 0xFF


def test_check_value():
    assert crc8_j1850(b"123456789") == 0x4B


@pytest.mark.parametrize(("hex_data", "crc"), AUTOSAR_VECTORS)
def test_autosar_vectors(hex_data, crc):
    assert crc8_j1850(bytes.fromhex(hex_data)) == crc
    assert bitwise_crc8(bytes.fromhex(hex_data)) == crc


def test_table_matches_bitwise_definition():
    rng = random.Random(4)
    for _ in range(500):
        data = bytes(rng.randrange(256) for _ in range(rng.randrange(0, 12)))
        assert crc8_j1850(data) == bitwise_crc8(data)


def test_frame_crc_covers_data_id_and_bytes_1_to_7():
    data = bytes.fromhex("00 05 10 27 F4 01 00 00")
    want = bitwise_crc8(bytes([0x00, 0x01]) + data[1:])
    assert frame_crc(0x100, data) == want
    assert frame_crc(0x100, b"\xAA" + data[1:]) == want  # byte 0 (the CRC itself) is excluded
    assert frame_crc(0x200, data) != want


def test_every_single_bit_flip_is_a_wrong_crc():
    frame = protect(0x100, bytes.fromhex("00 00 10 27 F4 01 00 00"), 7)
    for bit in range(64):
        bad = bytearray(frame)
        bad[bit // 8] ^= 1 << (bit % 8)
        rx = E2EReceiver(0x100)
        assert rx.check(bad) is E2EStatus.WRONG_CRC, bit


def test_frame_checked_under_another_id_is_rejected():
    frame = protect(0x100, bytes(8), 0)
    assert E2EReceiver(0x200).check(frame) is E2EStatus.WRONG_CRC
    assert E2EReceiver(0x100).check(frame) is E2EStatus.INITIAL


def test_protect_keeps_high_nibble_and_payload():
    frame = protect(0x200, bytes.fromhex("00 A0 11 22 33 44 55 66"), 9)
    assert frame[1] == 0xA9 and frame[2:] == bytes.fromhex("11 22 33 44 55 66")
    assert counter_of(frame) == 9


@pytest.mark.parametrize(("can_id", "data", "counter", "match"), [
    (0x100, bytes(8), 15, "counter must be 0..14"),
    (0x100, bytes(8), -1, "counter must be 0..14"),
    (0x800, bytes(8), 0, "11-bit"),
    (0x100, bytes(7), 0, "8 bytes"),
])
def test_protect_rejects_bad_arguments(can_id, data, counter, match):
    with pytest.raises(ValueError, match=match):
        protect(can_id, data, counter)


def test_sender_counts_0_to_14_and_wraps():
    tx = E2ESender(0x300)
    counters = [counter_of(tx.protect(bytes(8))) for _ in range(2 * COUNTER_MODULUS + 1)]
    assert counters == [*range(15), *range(15), 0]


def frame(counter: int, can_id: int = 0x100) -> bytes:
    """An otherwise empty frame with ``counter`` (0..15) and a good CRC."""
    data = bytearray(8)
    data[1] = counter
    data[0] = frame_crc(can_id, data)
    return bytes(data)


S = E2EStatus
# (counter or "bad-crc"/"short", expected status, expected lost)
SEQUENCE = [
    (5, S.INITIAL, 0), (6, S.OK, 0), (6, S.REPEATED, 0), (7, S.OK, 0), (9, S.OK_SOME_LOST, 1),
    (12, S.OK_SOME_LOST, 2), (1, S.WRONG_SEQUENCE, 0),  # delta 4: re-synchronises on 1
    (2, S.OK, 0), ("bad-crc", S.WRONG_CRC, 0), (3, S.OK, 0),  # a bad frame leaves the state
    (15, S.WRONG_SEQUENCE, 0), (4, S.OK, 0),  # counter 15 keeps the reference
    ("short", S.WRONG_CRC, 0), (14, S.WRONG_SEQUENCE, 0), (0, S.OK, 0),  # 14 -> 0 wraps
    (2, S.OK_SOME_LOST, 1),
]


def as_frame(step) -> bytes:
    if step == "bad-crc":
        return bytes([frame(0)[0] ^ 0x01, 0, 0, 0, 0, 0, 0, 0])
    if step == "short":
        return frame(1)[:7]
    return frame(step)


def test_receiver_classifies_a_sequence():
    rx = E2EReceiver(0x100)
    got = []
    for step, _, _ in SEQUENCE:
        status = rx.check(as_frame(step))
        got.append((step, status, rx.lost))
    assert got == [(step, status, lost) for step, status, lost in SEQUENCE]


def test_reset_makes_the_next_frame_initial():
    rx = E2EReceiver(0x100)
    assert rx.check(frame(3)) is S.INITIAL
    assert rx.check(frame(4)) is S.OK
    rx.reset()
    assert rx.check(frame(10)) is S.INITIAL


def test_bad_crc_before_first_frame_does_not_sync():
    rx = E2EReceiver(0x100)
    assert rx.check(as_frame("bad-crc")) is S.WRONG_CRC
    assert rx.check(frame(8)) is S.INITIAL


def test_accepted_statuses():
    assert {s for s in E2EStatus if s.accepted} == {S.OK, S.OK_SOME_LOST, S.INITIAL}


# ---- the twin against the firmware's own e2e.c ------------------------------------------------


@pytest.fixture(scope="module")
def c_e2e(tmp_path_factory):
    """firmware/core/e2e.c built as a shared library (host gcc)."""
    lib = tmp_path_factory.mktemp("e2e") / "libe2e.so"
    subprocess.run(["gcc", "-std=c99", "-O1", "-shared", "-fPIC", "-I", str(CORE),
                    str(CORE / "e2e.c"), "-o", str(lib)], check=True)
    dll = ctypes.CDLL(str(lib))
    dll.e2e_crc8.restype = ctypes.c_uint8
    dll.e2e_crc8.argtypes = [ctypes.c_char_p, ctypes.c_size_t]
    dll.e2e_check.restype = ctypes.c_int
    return dll


def c_status_names() -> list[str]:
    """Enumerators of e2e_status_t in declaration order (their values: E2E_OK = 0, then +1)."""
    header = (CORE / "e2e.h").read_text()
    body = re.search(r"typedef enum \{(.*?)\} e2e_status_t;", header, re.S).group(1)
    body = re.sub(r"/\*.*?\*/", "", body, flags=re.S)
    return re.findall(r"\bE2E_([A-Z_]+)\b", body)


def test_c_crc_matches(c_e2e):
    rng = random.Random(8)
    for _ in range(300):
        data = bytes(rng.randrange(256) for _ in range(rng.randrange(1, 12)))
        assert c_e2e.e2e_crc8(data, len(data)) == crc8_j1850(data)


def test_c_receiver_matches_on_random_traffic(c_e2e):
    """Random counters, corrupted CRCs and short frames: the C and Python receivers agree on
    every status and every lost count."""
    names = c_status_names()
    assert sorted(names) == sorted(s.value for s in E2EStatus)
    rng = random.Random(15)
    state = ctypes.create_string_buffer(64)  # opaque e2e_receiver_t, bigger than the struct
    c_e2e.e2e_receiver_reset(state)
    rx = E2EReceiver(0x100)
    counter = 0
    seen = set()
    for _ in range(3000):
        counter = (counter + rng.choice([0, 1, 1, 1, 2, 3, 4, 7])) % 16
        data = bytearray(frame(counter))
        data[2:] = bytes(rng.randrange(256) for _ in range(6))
        data[0] = frame_crc(0x100, data)
        if rng.random() < 0.1:
            data[rng.randrange(8)] ^= 1 << rng.randrange(8)
        if rng.random() < 0.03:
            data = data[:rng.randrange(8)]
        if rng.random() < 0.01:
            c_e2e.e2e_receiver_reset(state)
            rx.reset()
        c_status = names[c_e2e.e2e_check(state, ctypes.c_uint16(0x100), bytes(data), len(data))]
        py_status = rx.check(data)
        assert c_status == py_status.value, (list(data), counter)
        assert state.raw[2] == rx.lost  # e2e_receiver_t.lost: the third byte
        seen.add(py_status)
    assert seen == set(E2EStatus) - {S.NO_NEW_DATA}
