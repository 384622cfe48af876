"""The host half of test_bus_firmware's lock-step runs (build/hil/tests/<scenario>/: bus.log,
metrics.json, trace.npz), done where Python is fast: the float design run on the same road and
noise, which the firmware's RMS body acceleration must match within 1 % (as `python -m hil` adds
it after a run in the VM); and the candump log, which holds every frame, opens in cantools
(library and command line) and carries the forces the run recorded. In the emulated VM the
reference took about 10 s a run, the log parse as much, and the command line's start-up alone
over a minute. `make test-hil` runs this after its bus session with HIL_BUS_LOGS=1, where a
missing run is a failure; elsewhere it is skipped when the bus tests have not run."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from cantools.logreader import Parser

from codegen.inputs.protocol import DEFAULT_DBC, load_database
from hil.can.e2e import frame_crc
from hil.sim import scenarios
from hil.sim.run import add_reference
from hil.sim.sensors import SensorSet

RESULTS = Path(__file__).resolve().parents[2] / "build" / "hil" / "tests"
FRAMES = 5000   # 5 s at 1 kHz: test_bus_firmware's runs
REL_ERR_LIMIT = 0.01
STATUSES = (FRAMES - 1) // 10  # EcuStatus after every 10th answer but the last
SCENARIOS = ["class-b-30", "bump"]


def bus_log(name: str) -> Path:
    """The log of test_bus_firmware's run of ``name`` (its metrics and trace beside it): a failure
    when missing under HIL_BUS_LOGS=1, else a skip."""
    log = RESULTS / name / "bus.log"
    if not log.is_file():
        message = f"{log} is missing: the bus tests (make test-hil) write it"
        if os.environ.get("HIL_BUS_LOGS") == "1":
            pytest.fail(message)
        pytest.skip(message)
    return log


@pytest.mark.parametrize("name", SCENARIOS)
def test_firmware_run_matches_the_float_design(name, vehicle, real_design):
    out = bus_log(name).parent
    result = add_reference(out, scenarios.build(name, vehicle), vehicle,
                           real_design.link("float"), SensorSet.from_vehicle(vehicle))
    assert result["controller"] == "firmware" and result["duration_s"] == pytest.approx(5.0)
    assert result["reference"]["rel_err"] <= REL_ERR_LIMIT, result["reference"]


@pytest.mark.parametrize("name", SCENARIOS)
def test_cantools_reads_every_frame_and_the_forces_are_the_runs(name):
    log = bus_log(name)
    db = load_database()
    parsed = [frame for _, frame in Parser(log.open()).iterlines() if frame is not None]
    assert len(parsed) == 2 * FRAMES + STATUSES
    forces = [f for f in parsed if f.frame_id == 0x200]
    assert len(forces) == FRAMES and all(f.data[0] == frame_crc(0x200, f.data) for f in forces)
    logged = [db.decode_message(0x200, f.data)["Force"] for f in forces]
    with np.load(log.parent / "trace.npz") as trace:
        assert logged == pytest.approx(list(trace["force"]), abs=1e-9)


@pytest.mark.parametrize("name", SCENARIOS)
def test_cantools_command_line_decodes_every_frame_of_the_bus_log(name):
    log = bus_log(name)
    lines = log.read_text().splitlines()
    forces = sum(" 200#" in line for line in lines)
    statuses = sum(" 300#" in line for line in lines)
    assert forces == FRAMES and statuses == STATUSES
    decoded = subprocess.run([sys.executable, "-m", "cantools", "decode", str(DEFAULT_DBC)],
                             stdin=log.open(),
                             capture_output=True, text=True, check=True).stdout
    assert decoded.count("ForceCmd(") == forces and decoded.count("EcuStatus(") == statuses
    assert decoded.count("SensorFrame(") == sum(" 100#" in line for line in lines) == FRAMES
