"""Lock-step bench runs through the real firmware over SocketCAN (in the VM under `make test-hil`).

Acceptance: at least 5 s simulated on class-b-30 and on bump; constraints met, nothing lost, no E2E
error, the ECU ACTIVE without faults. The float design's run on the same road and noise, which
needs no bus, is made on the host afterwards, as `python -m hil` does after a VM run:
tests/hil/test_bus_logs.py checks the RMS body acceleration against it (within 1 %) and reads the
bus log back. The design is the real one (build/codegen/design.json), the one the firmware's
tables were generated from.
"""

from __future__ import annotations

from pathlib import Path

import pytest

from hil.can.link import firmware_link
from hil.sim import scenarios
from hil.sim.run import run_scenario

DURATION_S = 5.0
# Kept after the run (not a temporary directory) so that the metrics the tests checked can be read.
RESULTS = Path(__file__).resolve().parents[2] / "build" / "hil" / "tests"


@pytest.mark.bus
@pytest.mark.parametrize("name", ["class-b-30", "bump"])
def test_lockstep_run_through_the_firmware(name, vehicle, can_iface, ecu_binary):
    scenario = scenarios.build(name, vehicle)
    out = RESULTS / name
    out.mkdir(parents=True, exist_ok=True)
    log = out / "bus.log"
    with firmware_link(can_iface, log_path=log, period_s=vehicle.dt, binary=ecu_binary) as link:
        result = run_scenario(scenario, link, vehicle, out_dir=out, duration=DURATION_S,
                              seed=1, plots=False)
    n = round(DURATION_S / vehicle.dt)
    assert result["duration_s"] == pytest.approx(DURATION_S)
    frames = result["frames"]
    assert (frames["sent"], frames["received"], frames["lost"], frames["e2e_errors"],
            frames["stale"]) == (n, n, 0, 0, 0)
    # EcuStatus follows the answer to every 10th frame; the last one comes after the last answer
    # the run waits for, so a run of n steps sees (n - 1) // 10 of them.
    n_status = (n - 1) // 10
    assert frames["status_received"] == n_status
    status = result["ecu_status"]
    # Lock-step (triggered mode): the bench sets the pace, so no step counts as an overrun.
    assert status["mode"] == "ACTIVE" and status["fault_flags"] == 0, status
    assert status["overruns"] == 0, status
    assert (status["rejected_frames"], status["missed_frames"]) == (0, 0), status
    verdicts = {k: v for k, v in result["constraints"].items() if k.endswith("_ok")}
    assert len(verdicts) == 3 and all(verdicts.values()), result["constraints"]
    assert result["rms"]["force"] > 10.0  # the controller acts: not a passive run by accident

