"""Property tests (hypothesis) of the road-profile CSV reader: whatever the file holds,
read_profile_csv returns a valid profile or raises RoadError naming the file and the line (and the
column where one is at fault); never another exception, never a traceback."""

from __future__ import annotations

import math
import re

import numpy as np
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from hil.sim.road import RoadError, read_profile_csv

PROFILE = settings(max_examples=300, deadline=None, database=None, derandomize=True,
                   suppress_health_check=[HealthCheck.function_scoped_fixture])
# "<file>:<line>: ..." (a row, column named when one cell is at fault) or "<file>: ..." for the
# file as a whole (unreadable, too few rows).
NAMED = re.compile(r"^(?P<file>.+?)(:(?P<line>\d+))?: (column (distance_m|height_m): |"
                   r"header |need |cannot read road profile|not a CSV row: )")

cell = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True).map(repr),
    st.integers(-10**6, 10**6).map(str),
    st.sampled_from(["", " ", "nan", "inf", "-inf", "1e400", "0x10", "1_0", "  2.5 ", '"3"', "a",
                     "1,2", "\x00", "\u00a0", "٣"]),
    st.text(max_size=6),
)
row = st.lists(cell, min_size=0, max_size=4).map(",".join)


def check(path) -> None:
    try:
        profile = read_profile_csv(path)
    except RoadError as exc:
        message = str(exc)
        match = NAMED.match(message)
        assert match and match.group("file") == str(path), message
        return
    assert profile.distance.size >= 2 and profile.distance.size == profile.height.size
    assert np.all(np.diff(profile.distance) > 0)
    assert all(math.isfinite(v) for v in np.concatenate([profile.distance, profile.height]))


@PROFILE
@given(st.lists(row, max_size=8), st.booleans())
def test_random_rows_give_a_profile_or_a_line_named_error(tmp_path, rows, header):
    path = tmp_path / "road.csv"
    path.write_text("\n".join((["distance_m,height_m"] if header else []) + rows) + "\n",
                    encoding="utf-8")
    check(path)


@PROFILE
@given(st.lists(st.tuples(st.floats(-1e3, 1e3), st.floats(-1.0, 1.0)), min_size=2, max_size=8),
       st.binary(max_size=16), st.integers(0, 400))
def test_bytes_spliced_into_a_valid_file(tmp_path, points, junk, at):
    """A good profile with bytes (invalid UTF-8, NUL, CR, quotes, ...) spliced in somewhere."""
    text = "distance_m,height_m\n" + "".join(f"{d!r},{h!r}\n" for d, h in points)
    raw = text.encode()
    at = min(at, len(raw))
    path = tmp_path / "road.csv"
    path.write_bytes(raw[:at] + junk + raw[at:])
    check(path)


@PROFILE
@given(st.sampled_from(['"', '"distance_m","height_m"\n"0', "a" * 200_000, "\r\r\n", "\x00",
                        "distance_m,height_m\n0,0\n1,\"1\n2\",0\n"]))
def test_csv_edge_cases(tmp_path, text):
    path = tmp_path / "road.csv"
    path.write_text("distance_m,height_m\n0,0\n" + text, encoding="utf-8")
    check(path)
