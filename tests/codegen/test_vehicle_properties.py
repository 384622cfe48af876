"""Property tests (hypothesis) of the vehicle-file loader: whatever the file holds, load_vehicle
returns a valid Vehicle or raises VehicleFileError naming the file and the field (or the TOML line);
never another exception, never a traceback."""

from __future__ import annotations

import math
import re
from pathlib import Path

from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from codegen.inputs.vehicle import DEFAULT_VEHICLE, VehicleFileError, load_vehicle

PAPER = DEFAULT_VEHICLE.read_text(encoding="utf-8")
LINES = PAPER.splitlines()
ASSIGNMENTS = [i for i, line in enumerate(LINES) if re.match(r"\w+\s*=", line)]
SECTIONS = sorted({line for line in LINES if line.startswith("[")})
# A field-named message: "<file>: [section] key: rule, got value", "<file>: [section]: ..." or
# "<file>: key: ..." (top level), or a syntax error with its line, or an unreadable file.
NAMED = re.compile(r"^(?P<file>.+?): (\[[\w.]+\]( \w+)?|\w+): \S|"
                   r"^(?P<file2>.+?): (TOML syntax error: .*\((at line \d+|at end of document)|"
                   r"cannot read vehicle file)")
PROFILE = settings(max_examples=300, deadline=None, database=None, derandomize=True,
                   suppress_health_check=[HealthCheck.function_scoped_fixture])

# TOML right-hand sides of every type, including the awkward ones.
finite = st.floats(allow_nan=False, allow_infinity=False)
literal = st.one_of(
    finite.map(repr), st.sampled_from(["nan", "inf", "-inf", "+inf", "-0.0", "0", "1e309"]),
    st.integers(-(2**63), 2**63 - 1).map(str),
    st.booleans().map(lambda b: "true" if b else "false"),
    st.text(max_size=8).map(lambda s: '"' + s.replace("\\", "").replace('"', "") + '"'),
    st.lists(finite.map(repr), max_size=4).map(lambda xs: "[" + ", ".join(xs) + "]"),
    st.lists(st.booleans().map(str).map(str.lower), min_size=1, max_size=3)
    .map(lambda xs: "[" + ", ".join(xs) + "]"),
    st.sampled_from(["{}", "{ a = 1 }", "1979-05-27", "07:32:00", "[[1], [2]]", '"B"', '"Z"',
                     "[0.2, 0.1]", "[]", '"SuspDefl"', "0x10", "1_000.0"]),
    st.text(max_size=12),  # anything at all, often not TOML
)


def edit(rng_choices: list, lines: list[str]) -> str:
    """Apply (kind, index, text) edits to the paper file's lines."""
    out = list(lines)
    for kind, index, text in rng_choices:
        if kind == "value" and ASSIGNMENTS:
            i = ASSIGNMENTS[index % len(ASSIGNMENTS)]
            if i < len(out) and "=" in out[i]:
                out[i] = out[i].split("=", 1)[0] + "= " + text
        elif kind == "delete" and out:
            del out[index % len(out)]
        elif kind == "duplicate" and out:
            out.insert(index % len(out), out[index % len(out)])
        elif kind == "insert":
            out.insert(index % (len(out) + 1), text)
        elif kind == "new-key":
            out.insert(index % (len(out) + 1), f"extra_{index % 7} = {text}")
        elif kind == "section":
            out.insert(index % (len(out) + 1), SECTIONS[index % len(SECTIONS)])
    return "\n".join(out) + "\n"


edits = st.lists(st.tuples(st.sampled_from(["value", "value", "value", "delete", "duplicate",
                                            "insert", "new-key", "section"]),
                           st.integers(0, 10_000), literal), min_size=1, max_size=4)


def check(path: Path) -> None:
    try:
        vehicle = load_vehicle(path)
    except VehicleFileError as exc:
        message = str(exc)
        match = NAMED.match(message)
        assert match, message
        assert (match.group("file") or match.group("file2")) in (str(path), path.name), message
        assert "\n" not in message.split(": ", 2)[-1] or "TOML" in message, message
        return
    numbers = [v for v in vars(vehicle).values() if isinstance(v, float)]
    assert all(math.isfinite(v) for v in numbers)
    assert 0 < vehicle.mu < vehicle.ms and vehicle.f_max > 0 and vehicle.s_max > 0


@PROFILE
@given(edits)
def test_random_edits_give_a_vehicle_or_a_field_named_error(tmp_path, changes):
    path = tmp_path / "edited.toml"
    path.write_text(edit(changes, LINES), encoding="utf-8")
    check(path)


@PROFILE
@given(st.binary(max_size=64), st.integers(0, len(PAPER)))
def test_random_bytes_anywhere_give_a_field_named_error(tmp_path, junk, at):
    """Bytes spliced into the file, including invalid UTF-8 and NUL."""
    path = tmp_path / "spliced.toml"
    raw = PAPER.encode()
    path.write_bytes(raw[:at] + junk + raw[at:])
    check(path)


@PROFILE
@given(st.integers(0, len(PAPER)))
def test_truncated_file_gives_a_field_named_error(tmp_path, at):
    path = tmp_path / "truncated.toml"
    path.write_text(PAPER[:at], encoding="utf-8")
    check(path)
