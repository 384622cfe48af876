"""The candump logs the lock-step bus runs leave (build/hil/tests/<scenario>/bus.log, written by
tests/hil/test_bus_firmware.py) open in the cantools command line, on the host where an engineer
reads them. `make test-hil` runs this after its bus session with HIL_BUS_LOGS=1, where a missing
log is a failure; elsewhere it is skipped when the bus tests have not run."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

from codegen.inputs.protocol import DEFAULT_DBC

RESULTS = Path(__file__).resolve().parents[2] / "build" / "hil" / "tests"
FRAMES = 5000   # 5 s at 1 kHz: test_bus_firmware's runs


@pytest.mark.parametrize("name", ["class-b-30", "bump"])
def test_cantools_command_line_decodes_every_frame_of_the_bus_log(name):
    log = RESULTS / name / "bus.log"
    if not log.is_file():
        message = f"{log} is missing: the bus tests (make test-hil) write it"
        if os.environ.get("HIL_BUS_LOGS") == "1":
            pytest.fail(message)
        pytest.skip(message)
    lines = log.read_text().splitlines()
    forces = sum(" 200#" in line for line in lines)
    statuses = sum(" 300#" in line for line in lines)
    assert forces == FRAMES and statuses == (FRAMES - 1) // 10
    decoded = subprocess.run([sys.executable, "-m", "cantools", "decode", str(DEFAULT_DBC)],
                             stdin=log.open(),
                             capture_output=True, text=True, check=True).stdout
    assert decoded.count("ForceCmd(") == forces and decoded.count("EcuStatus(") == statuses
    assert decoded.count("SensorFrame(") == sum(" 100#" in line for line in lines) == FRAMES
