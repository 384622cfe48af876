"""The lean frame codecs against cantools, bit for bit, on every frame of the DBC."""

from __future__ import annotations

import random

import cantools
import pytest

from codegen.inputs.protocol import load_database
from hil.can.codec import CodecError, FrameCodec


@pytest.fixture(scope="module")
def db():
    return load_database()


def random_raw(signal, rng: random.Random) -> int:
    low, high = ((-(1 << (signal.length - 1)), (1 << (signal.length - 1)) - 1) if signal.is_signed
                 else (0, (1 << signal.length) - 1))
    return rng.randint(low, high)


@pytest.mark.parametrize("frame", ["SensorFrame", "ForceCmd", "EcuStatus"])
def test_encode_and_decode_match_cantools(db, frame):
    message = db.get_message_by_name(frame)
    codec = FrameCodec(message)
    rng = random.Random(frame)
    for _ in range(2000):
        raw = {s.name: random_raw(s, rng) for s in message.signals}
        phys = {s.name: raw[s.name] * s.scale + s.offset for s in message.signals}
        want = message.encode(phys, strict=False)
        assert codec.encode(phys, strict=False) == want
        assert codec.decode_raw(want) == message.decode(want, scaling=False, decode_choices=False)


def test_strict_range_and_field_width_are_enforced(db):
    codec = FrameCodec(db.get_message_by_name("SensorFrame"))
    assert codec.encode({"SuspDefl": 0.1, "BodyAcc": -40.0})  # the DBC's edges are inside
    with pytest.raises(CodecError, match=r"SensorFrame\.SuspDefl: .*outside the DBC range"):
        codec.encode({"SuspDefl": 0.1001})
    assert codec.encode({"SuspDefl": 0.2}, strict=False)[2:4] == (20000).to_bytes(2, "little")
    with pytest.raises(CodecError, match=r"SensorFrame\.BodyAcc: .*16-bit field"):
        codec.encode({"BodyAcc": 70.0}, strict=False)
    with pytest.raises(CodecError, match="no signal 'Speed'"):
        codec.encode({"Speed": 1.0})


def test_big_endian_signals_are_refused():
    db = cantools.database.load_string(
        'VERSION ""\nBS_:\nBU_: A\nBO_ 1 M: 8 A\n SG_ S : 7|16@0+ (1,0) [0|65535] "" A\n',
        database_format="dbc")
    with pytest.raises(CodecError, match="M.S: big-endian"):
        FrameCodec(db.get_message_by_name("M"))
