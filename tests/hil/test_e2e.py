"""hil.can.e2e: AUTOSAR E2E Profile 1 against published vectors, the independent ``autosar-e2e``
package (PyPI, its own C implementation) on the DBC's three frames, and our C
(firmware/core/e2e.c)."""

from __future__ import annotations

import ctypes
import random
import re
import subprocess
from pathlib import Path

import e2e as autosar_e2e  # the autosar-e2e package
import pytest

from codegen.inputs.protocol import load_database
from hil.can.e2e import (
    COUNTER_MODULUS,
    MAX_COUNTER,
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


def bitwise_crc8(data: bytes, init: int = 0xFF, xor_out: int = 0xFF) -> int:
    """Reference CRC-8 (poly 0x1D) one bit at a time, as the standard describes it: shift each
    message bit into the register MSB first."""
    reg = init
    for byte in data:
        for i in range(7, -1, -1):
            top = (reg >> 7) ^ (byte >> i & 1)
            reg = (reg << 1) & 0xFF
            if top:
                reg ^= 0x1D
    return reg ^ xor_out


def test_check_value():
    assert crc8_j1850(b"123456789") == 0x4B


@pytest.mark.parametrize(("hex_data", "crc"), AUTOSAR_VECTORS)
def test_autosar_vectors(hex_data, crc):
    assert crc8_j1850(bytes.fromhex(hex_data)) == crc
    assert bitwise_crc8(bytes.fromhex(hex_data)) == crc
    assert autosar_e2e.crc.calculate_crc8(bytes.fromhex(hex_data)) == crc


def test_table_matches_bitwise_definition_and_chains():
    rng = random.Random(4)
    for _ in range(500):
        data = bytes(rng.randrange(256) for _ in range(rng.randrange(0, 12)))
        cut = rng.randrange(len(data) + 1)
        assert crc8_j1850(data) == bitwise_crc8(data)
        # a later call continues from the previous result, as Crc_CalculateCRC8 defines it
        assert crc8_j1850(data[cut:], crc8_j1850(data[:cut]), first_call=False) == crc8_j1850(data)
        start = rng.randrange(256)
        assert crc8_j1850(data, start, first_call=False) == \
            autosar_e2e.crc.calculate_crc8(data, start, first_call=False)


def test_frame_crc_is_the_profile_1_chain():
    """The chain starts the register at 0xFF ^ 0xFF = 0 and the final ^ 0xFF undoes the library's:
    a plain CRC-8 without init or final XOR over [id_lo, id_hi, bytes 1..7]."""
    data = bytes.fromhex("00 05 10 27 F4 01 00 00")
    want = bitwise_crc8(bytes([0x00, 0x01]) + data[1:], init=0x00, xor_out=0x00)
    assert frame_crc(0x100, data) == want
    assert frame_crc(0x100, b"\xAA" + data[1:]) == want  # byte 0 (the CRC itself) is excluded
    assert frame_crc(0x200, data) != want
    # the package's own example (data ID 0x123, zeros, counter 0 and 1)
    assert frame_crc(0x123, bytes(8)) == 0xCC
    assert frame_crc(0x123, bytes([0, 1, 0, 0, 0, 0, 0, 0])) == 0x91


def e2e_frames() -> list[tuple[str, int, int]]:
    """(name, data ID, E2E header byte offset) of every DBC frame; the data ID is the CAN id, the
    CRC is the 8-bit signal ending in "CRC", the counter the 4-bit one ending in "Counter" in the
    low nibble of the next byte (Profile 1's layout at a byte offset)."""
    frames = []
    for msg in load_database().messages:
        crc = next(s for s in msg.signals if s.name.endswith("CRC"))
        counter = next(s for s in msg.signals if s.name.endswith("Counter"))
        assert (crc.length, counter.length) == (8, 4), msg.name
        assert crc.start % 8 == 0 and counter.start == crc.start + 8, msg.name
        assert msg.length == 8 and not crc.is_signed and not counter.is_signed
        frames.append((msg.name, msg.frame_id, crc.start // 8))
    return frames


FRAMES = e2e_frames()


def test_every_dbc_frame_is_covered():
    assert {(name, data_id, offset) for name, data_id, offset in FRAMES} == {
        ("SensorFrame", 0x100, 0), ("ForceCmd", 0x200, 0), ("EcuStatus", 0x300, 0)}


def package_protect(data_id: int, offset: int, data: bytes) -> bytes:
    out = bytearray(data)
    autosar_e2e.p01.e2e_p01_protect(out, data_id, data_id_mode=autosar_e2e.p01.E2E_P01_DATAID_BOTH,
                                    offset=offset, increment_counter=False)
    return bytes(out)


def package_check(data_id: int, offset: int, data: bytes) -> bool:
    return autosar_e2e.p01.e2e_p01_check(bytearray(data), data_id, offset=offset,
                                         data_id_mode=autosar_e2e.p01.E2E_P01_DATAID_BOTH)


@pytest.mark.parametrize(("name", "data_id", "offset"), FRAMES)
def test_crc_equals_the_package_on_random_payloads_and_counters(name, data_id, offset):
    rng = random.Random(data_id)
    tx = E2ESender(data_id, counter=rng.randrange(COUNTER_MODULUS))
    for _ in range(2000):
        payload = bytes(rng.randrange(256) for _ in range(8))
        ours = tx.protect(payload)
        assert ours == package_protect(data_id, offset, ours), (name, ours.hex())
        assert package_check(data_id, offset, ours)


def test_package_increments_the_counter_as_our_sender_does():
    data = bytearray(8)
    tx = E2ESender(0x200)
    ours = [tx.protect(bytes(8)) for _ in range(2 * COUNTER_MODULUS)]
    data[1] = MAX_COUNTER  # the package increments before stamping: 14 -> 0 first
    for frame in ours:
        autosar_e2e.p01.e2e_p01_protect(data, 0x200)
        assert bytes(data) == frame


def test_every_single_bit_flip_is_a_wrong_crc():
    frame = protect(0x100, bytes.fromhex("00 00 10 27 F4 01 00 00"), 7)
    for bit in range(64):
        bad = bytearray(frame)
        bad[bit // 8] ^= 1 << (bit % 8)
        rx = E2EReceiver(0x100)
        assert rx.check(bad) is E2EStatus.WRONG_CRC, bit
        assert not package_check(0x100, 0, bytes(bad))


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
# (counter, "bad-crc", "short" or "no-data"; expected status; expected LostData or None), for the
# default receiver (MaxDeltaCounterInit 2, MaxNoNewOrRepeatedData 14, SyncCounterInit 1). The
# comments give MaxDeltaCounter after its per-call increment.
SEQUENCE = [
    (5, S.INITIAL, 0), (6, S.OK, 0), (6, S.REPEATED, None), (7, S.OK, 0),
    (9, S.OK_SOME_LOST, 1), (12, S.OK_SOME_LOST, 2),  # delta 3 <= 3
    (1, S.WRONG_SEQUENCE, None),  # delta 4 > 3: re-based on 1 (SyncCounterInit > 0)
    (2, S.SYNC, 0), (3, S.OK, 0),  # one continuous frame before OK again
    ("bad-crc", S.WRONG_CRC, None), (5, S.OK_SOME_LOST, 1),  # 4 calls since 3: delta 2 <= 4
    (15, S.WRONG_CRC, None), ("short", S.WRONG_CRC, None),  # counter 15 / DLC 7: no protection
    ("no-data", S.NO_NEW_DATA, None), (10, S.OK_SOME_LOST, 4),  # MaxDeltaCounter 6 by now
    (14, S.WRONG_SEQUENCE, None), (0, S.SYNC, 0), (1, S.OK, 0),  # 14 -> 0 wraps
    *[("no-data", S.NO_NEW_DATA, None)] * 16, (9, S.OK_SOME_LOST, 7),  # MaxDeltaCounter <= 14
]


def as_frame(step) -> bytes:
    if step == "bad-crc":
        return bytes([frame(0)[0] ^ 0x01, 0, 0, 0, 0, 0, 0, 0])
    if step == "short":
        return frame(1)[:7]
    return frame(step)


def run_steps(rx: E2EReceiver, steps) -> list:
    got = []
    for step in steps:
        status = rx.check_no_data() if step == "no-data" else rx.check(as_frame(step))
        got.append((step, status, rx.lost if status.accepted or status is S.SYNC else None))
    return got


def test_receiver_classifies_a_sequence():
    got = run_steps(E2EReceiver(0x100, sync_counter_init=1), [step for step, _, _ in SEQUENCE])
    assert got == SEQUENCE


def test_max_delta_counter_as_the_standard_explains_it():
    """SWS E2E: after counter 1 with MaxDeltaCounterInit 1 the next reception may have 2 or 3,
    not 4."""
    for last, status in [(2, S.OK), (3, S.OK_SOME_LOST), (4, S.WRONG_SEQUENCE)]:
        rx = E2EReceiver(0x100, max_delta_counter_init=1)
        assert [s for _, s, _ in run_steps(rx, [1, last])] == [S.INITIAL, status]


def test_without_sync_a_wrong_sequence_keeps_the_reference():
    rx = E2EReceiver(0x100, sync_counter_init=0)
    got = [s for _, s, _ in run_steps(rx, [3, 4, 9, 10, 5])]
    assert got == [S.INITIAL, S.OK, S.WRONG_SEQUENCE, S.WRONG_SEQUENCE, S.OK]  # 4 -> 5


def test_long_no_new_or_repeated_data_needs_sync_frames():
    rx = E2EReceiver(0x100, max_delta_counter_init=1, max_no_new_or_repeated_data=2,
                     sync_counter_init=2)
    steps = [0, "no-data", "no-data", "no-data", 1, 2, 3, 3, 3, 3, 4, 5, 6]
    assert [s for _, s, _ in run_steps(rx, steps)] == [
        S.INITIAL, S.NO_NEW_DATA, S.NO_NEW_DATA, S.NO_NEW_DATA, S.SYNC, S.SYNC, S.OK,
        S.REPEATED, S.REPEATED, S.REPEATED, S.SYNC, S.SYNC, S.OK]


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


@pytest.mark.parametrize("field", ["max_delta_counter_init", "max_no_new_or_repeated_data",
                                   "sync_counter_init"])
def test_receiver_config_out_of_range_is_named(field):
    with pytest.raises(ValueError, match=field):
        E2EReceiver(0x100, **{field: 15})


def random_traffic(rng: random.Random, data_id: int, n: int):
    """Frames of one sender with repeats, gaps, old replays, corruptions, counter 15, short frames,
    and empty periods (None)."""
    tx = E2ESender(data_id, counter=rng.randrange(COUNTER_MODULUS))
    history = []
    for _ in range(n):
        kind = rng.choices(["next", "repeat", "gap", "old", "flip", "c15", "short", "none"],
                           [60, 6, 8, 4, 8, 2, 2, 10])[0]
        if kind == "none":
            yield None
            continue
        if kind == "gap":
            tx.counter = (tx.counter + rng.randrange(1, 14)) % COUNTER_MODULUS
        data = tx.protect(bytes(rng.randrange(256) for _ in range(8)))
        if kind in ("repeat", "old") and history:
            data = history[-1] if kind == "repeat" else rng.choice(history)
        elif kind == "flip":
            bad = bytearray(data)
            bad[rng.randrange(8)] ^= 1 << rng.randrange(8)
            data = bytes(bad)
        elif kind == "c15":
            bad = bytearray(data)
            bad[1] |= 0x0F
            bad[0] = frame_crc(data_id, bad)  # a good CRC over an impossible counter
            data = bytes(bad)
        elif kind == "short":
            data = data[:rng.randrange(8)]
        history.append(data)
        yield data


@pytest.mark.parametrize(("name", "data_id", "offset"), FRAMES)
def test_receiver_agrees_with_the_package_check_on_random_sequences(name, data_id, offset):
    """The package's E2E_P01 check is stateless (CRC and counter range): our receiver calls a
    frame WRONG_CRC exactly when the package rejects it, whatever the sequence around it."""
    rng = random.Random(3 * data_id)
    rx = E2EReceiver(data_id)
    seen = set()
    for data in random_traffic(rng, data_id, 3000):
        if data is None:
            seen.add(rx.check_no_data())
            continue
        status = rx.check(data)
        seen.add(status)
        if len(data) == 8:
            assert (status is not S.WRONG_CRC) == package_check(data_id, offset, data), \
                (name, data.hex(), status)
        else:
            assert status is S.WRONG_CRC
    assert seen == set(E2EStatus), name


# ---- the twin against the firmware's own e2e.c ------------------------------------------------


class CConfig(ctypes.Structure):
    _fields_ = [("max_delta_counter_init", ctypes.c_uint8),
                ("max_no_new_or_repeated_data", ctypes.c_uint8),
                ("sync_counter_init", ctypes.c_uint8)]


class CReceiver(ctypes.Structure):
    """e2e_receiver_t."""

    _fields_ = [("config", CConfig), ("wait_for_first_data", ctypes.c_bool),
                ("last_valid_counter", ctypes.c_uint8), ("max_delta_counter", ctypes.c_uint8),
                ("lost", ctypes.c_uint8), ("no_new_or_repeated", ctypes.c_uint8),
                ("sync_counter", ctypes.c_uint8)]


STATE_FIELDS = ("wait_for_first_data", "last_valid_counter", "max_delta_counter", "lost",
                "no_new_or_repeated", "sync_counter")


@pytest.fixture(scope="module")
def c_e2e(tmp_path_factory):
    """firmware/core/e2e.c built as a shared library (host gcc)."""
    lib = tmp_path_factory.mktemp("e2e") / "libe2e.so"
    subprocess.run(["gcc", "-std=c99", "-O1", "-shared", "-fPIC", "-I", str(CORE),
                    str(CORE / "e2e.c"), "-o", str(lib)], check=True)
    dll = ctypes.CDLL(str(lib))
    dll.e2e_crc8.restype = ctypes.c_uint8
    dll.e2e_crc8.argtypes = [ctypes.c_char_p, ctypes.c_size_t, ctypes.c_uint8, ctypes.c_bool]
    dll.e2e_frame_crc.restype = ctypes.c_uint8
    dll.e2e_frame_crc.argtypes = [ctypes.c_uint16, ctypes.c_char_p]
    dll.e2e_check.restype = ctypes.c_int
    dll.e2e_check.argtypes = [ctypes.POINTER(CReceiver), ctypes.c_uint16, ctypes.c_char_p,
                              ctypes.c_uint8]
    dll.e2e_check_no_data.restype = ctypes.c_int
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
        start, first = rng.randrange(256), rng.random() < 0.5
        assert c_e2e.e2e_crc8(data, len(data), start, first) == crc8_j1850(data, start, first)


@pytest.mark.parametrize(("name", "data_id", "offset"), FRAMES)
def test_c_frame_crc_equals_the_package(c_e2e, name, data_id, offset):
    rng = random.Random(data_id + 1)
    for _ in range(1000):
        data = bytearray(rng.randrange(256) for _ in range(8))
        data[1] = (data[1] & 0xF0) | rng.randrange(COUNTER_MODULUS)
        assert c_e2e.e2e_frame_crc(data_id, bytes(data)) == \
            package_protect(data_id, offset, bytes(data))[0], name


@pytest.mark.parametrize("config", [(2, 14, 1), (2, 14, 0), (1, 2, 2), (0, 0, 0), (14, 14, 14)])
def test_c_receiver_matches_on_random_traffic(c_e2e, config):
    """Random sequences on every configuration corner: the C and Python receivers agree on every
    status and on every field of the state."""
    names = c_status_names()
    assert sorted(names) == sorted(s.value for s in E2EStatus)
    rng = random.Random(sum(config))
    state = CReceiver()
    c_e2e.e2e_receiver_init(ctypes.byref(state), ctypes.byref(CConfig(*config)))
    rx = E2EReceiver(0x100, *config)
    for data in random_traffic(rng, 0x100, 3000):
        if rng.random() < 0.005:
            c_e2e.e2e_receiver_reset(ctypes.byref(state))
            rx.reset()
        if data is None:
            c_status = names[c_e2e.e2e_check_no_data(ctypes.byref(state))]
            py_status = rx.check_no_data()
        else:
            c_status = names[c_e2e.e2e_check(ctypes.byref(state), 0x100, data, len(data))]
            py_status = rx.check(data)
        assert c_status == py_status.value, data
        assert {f: getattr(state, f) for f in STATE_FIELDS} == \
            {f: getattr(rx, f) for f in STATE_FIELDS}
