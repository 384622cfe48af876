"""can-utils against the firmware on the real bus: candump shows the ECU's frames, cansend drives
it (in the VM under `make test-hil`)."""

from __future__ import annotations

import io
import subprocess
import time

import pytest
from cantools.logreader import Parser

from codegen.inputs.protocol import load_database
from hil.can.e2e import E2EReceiver, E2EStatus, protect
from hil.can.ecu_process import EcuProcess, can_receivers

FRAMES = 12


def sensor_frame_hex(db, counter: int, defl_m: float, acc_m_s2: float) -> str:
    data = db.encode_message("SensorFrame", {"SensorCRC": 0, "SensorCounter": 0,
                                             "SuspDefl": defl_m, "BodyAcc": acc_m_s2})
    return protect(0x100, data, counter).hex().upper()


@pytest.mark.bus
def test_cansend_drives_the_ecu_and_candump_shows_its_frames(can_iface, ecu_binary, tmp_path):
    db = load_database()
    with EcuProcess(can_iface, log_path=tmp_path / "ecu.log", binary=ecu_binary,
                    timeout_ms=60_000):
        before = can_receivers(can_iface)
        dump = subprocess.Popen(["candump", "-L", f"{can_iface},200:7FF,300:7FF"],
                                stdout=subprocess.PIPE, text=True)
        deadline = time.monotonic() + 5
        while 0 <= can_receivers(can_iface) <= before and time.monotonic() < deadline:
            time.sleep(0.01)
        if can_receivers(can_iface) < 0:
            time.sleep(2.0)  # no receiver list to watch: give candump time to bind (TCG VM)
        try:
            for k in range(FRAMES):
                subprocess.run(["cansend", can_iface,
                                f"100#{sensor_frame_hex(db, k % 15, 0.005 * k, -1.5)}"],
                               check=True)
            time.sleep(1.0)  # the last ForceCmd, on a slow VM
        finally:
            dump.terminate()
            out, _ = dump.communicate(timeout=5)
    frames = [f for _, f in Parser(io.StringIO(out)).iterlines() if f is not None]
    forces = [f for f in frames if f.frame_id == 0x200]
    statuses = [f for f in frames if f.frame_id == 0x300]
    assert len(forces) == FRAMES and len(statuses) == FRAMES // 10, out
    rx = E2EReceiver(0x200)
    checks = [rx.check(f.data) for f in forces]
    assert checks == [E2EStatus.INITIAL] + [E2EStatus.OK] * (FRAMES - 1)
    echoes = [db.decode_message(0x200, f.data)["SensorCounterEcho"] for f in forces]
    assert echoes == list(range(FRAMES))
    status = db.decode_message(0x300, statuses[0].data, decode_choices=True)
    assert str(status["EcuMode"]) == "ACTIVE" and status["FaultFlags"] & ~0x10 == 0  # 0x10: overrun
    assert status["RejectedFrames"] == 0
