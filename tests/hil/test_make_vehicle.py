"""The build follows VEHICLE by content, not by mtimes, and the design refusal's advice works.

``make`` runs for real on the repository's Makefile, into a temporary BUILD, with a stand-in for
``$(PY) -m codegen`` (PY=...) that logs what it was run on and writes the test design for that
vehicle (conftest ``fixture_design``) when asked to, so the rules are tested without the design run.
"""

from __future__ import annotations

import json
import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

from codegen.inputs.vehicle import DEFAULT_VEHICLE, load_vehicle
from hil.sim.controllers import DesignError, load_design

REPO = Path(__file__).resolve().parents[2]
CONFTEST = str(Path(__file__).parent / "conftest.py")

FAKE_CODEGEN = f"""#!{sys.executable}
import importlib.util, json, os, sys
from pathlib import Path

args = sys.argv[1:]
assert args[:2] == ["-m", "codegen"], args
opt = {{k: v for k, v in zip(args, args[1:]) if k.startswith("--")}}
with open(Path(opt["--build-dir"]) / "codegen-runs.log", "a") as log:
    log.write(opt["--vehicle"] + "\\n")
out = Path(opt["--build-dir"]) / "design.json"
if os.environ.get("FAKE_CODEGEN_DESIGN") != "1":
    out.write_text("{{}}")  # testing the rules only: no design needed
    sys.exit(0)
spec = importlib.util.spec_from_file_location("hil_conftest", {CONFTEST!r})
conftest = importlib.util.module_from_spec(spec)
spec.loader.exec_module(conftest)
from codegen.inputs.vehicle import load_vehicle
out.write_text(json.dumps(conftest.fixture_design(load_vehicle(opt["--vehicle"]))))
"""


@pytest.fixture
def build(tmp_path):
    """(run make with the stand-in, list of vehicles codegen ran on, the build directory)."""
    fake = tmp_path / "fake-python"
    fake.write_text(FAKE_CODEGEN)
    fake.chmod(0o755)
    build_dir = tmp_path / "build"
    (build_dir / "codegen").mkdir(parents=True)

    def make(*targets: str, vehicle: str | None = None,
             design: bool = False) -> subprocess.CompletedProcess:
        cmd = ["make", "-s", "--no-print-directory", "-C", str(REPO), *targets,
               f"BUILD={build_dir}", f"PY={fake}"]
        if vehicle is not None:
            cmd.append(f"VEHICLE={vehicle}")
        env = dict(os.environ, PYTHONPATH=str(REPO), FAKE_CODEGEN_DESIGN=str(int(design)))
        return subprocess.run(cmd, capture_output=True, text=True, env=env, timeout=120)

    def runs() -> list[str]:
        log = build_dir / "codegen" / "codegen-runs.log"
        return log.read_text().split() if log.exists() else []

    return make, runs, build_dir


@pytest.fixture
def other_vehicle(tmp_path) -> Path:
    """The paper vehicle with one more comment line: same values, another file hash."""
    path = tmp_path / "a.toml"
    path.write_text(DEFAULT_VEHICLE.read_text() + "\n# another vehicle file\n")
    return path


def test_design_json_follows_the_vehicle_not_mtimes(build, other_vehicle):
    make, runs, _ = build
    default = str(DEFAULT_VEHICLE.relative_to(REPO))
    assert make("design-json", vehicle=str(other_vehicle)).returncode == 0
    assert runs() == [str(other_vehicle)]
    assert make("design-json", vehicle=str(other_vehicle)).returncode == 0
    assert runs() == [str(other_vehicle)]  # up to date: not run again
    assert make("design-json").returncode == 0  # the default vehicle, older than design.json
    assert runs() == [str(other_vehicle), default]
    # an edit that keeps the old mtime still rebuilds: the stamp holds the content hash
    old = other_vehicle.stat().st_mtime - 3600
    assert make("design-json", vehicle=str(other_vehicle)).returncode == 0
    other_vehicle.write_text(other_vehicle.read_text() + "# edited\n")
    os.utime(other_vehicle, (old, old))
    assert make("design-json", vehicle=str(other_vehicle)).returncode == 0
    assert runs() == [str(other_vehicle), default, str(other_vehicle), str(other_vehicle)]


def test_missing_vehicle_is_named(build, tmp_path):
    make, runs, _ = build
    result = make("design-json", vehicle=str(tmp_path / "nope.toml"))
    assert result.returncode != 0 and "nope.toml" in result.stderr
    assert runs() == []


def test_refusal_advice_works_when_followed(build, other_vehicle):
    """A design made from another vehicle is refused with a make command; running exactly that
    command makes a design the bench accepts (the loop the issue reported is gone)."""
    make, runs, build_dir = build
    assert make("design-json", vehicle=str(other_vehicle), design=True).returncode == 0
    design_path = build_dir / "codegen" / "design.json"
    vehicle = load_vehicle(DEFAULT_VEHICLE)
    with pytest.raises(DesignError) as refused:
        load_design(vehicle, design_path)
    advice = re.search(r"`make ([^`]*)`", str(refused.value))
    assert advice, str(refused.value)
    words = advice.group(1).split()
    targets = [w for w in words if "=" not in w]
    assignments = dict(w.split("=", 1) for w in words if "=" in w)
    assert set(assignments) == {"VEHICLE"}, words
    assert make(*targets, vehicle=assignments["VEHICLE"], design=True).returncode == 0
    assert len(runs()) == 2
    assert json.loads(design_path.read_text())["vehicle_sha256"] == vehicle.sha256
    load_design(vehicle, design_path)  # accepted now


def test_stamp_records_path_and_hash(build, other_vehicle):
    make, _, build_dir = build
    assert make("design-json", vehicle=str(other_vehicle)).returncode == 0
    path, digest = (build_dir / "codegen" / "vehicle.stamp").read_text().split()
    assert path == str(other_vehicle) and digest == load_vehicle(other_vehicle).sha256



def test_make_hil_regenerates_only_for_another_vehicle(build, other_vehicle):
    """`make hil` (firmware controller) regenerates firmware/generated/ when its banner's vehicle
    hash is not VEHICLE's, and only then (make -n: recursive makes print what they would do)."""
    make, runs, _ = build
    other = make("-n", "hil", "SCENARIO=bump", vehicle=str(other_vehicle))
    assert other.returncode == 0, other.stderr
    # regen's command (design-json's has --reports-only first)
    assert re.search(rf"-m codegen --vehicle {re.escape(str(other_vehicle))} --dbc", other.stdout)
    same = make("-n", "hil", "SCENARIO=bump")
    assert same.returncode == 0, same.stderr
    assert not re.search(r"-m codegen --vehicle \S+ --dbc", same.stdout), same.stdout
    assert runs() == []  # nothing was run for real
