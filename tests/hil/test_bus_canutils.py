"""can-utils against the firmware on the real bus: candump shows the ECU's frames, cansend drives
it (in the VM under `make test-hil`)."""

from __future__ import annotations

import io
import queue
import subprocess
import threading
import time

import pytest
from cantools.logreader import Parser

from codegen.inputs.protocol import load_database
from hil.can.e2e import E2EReceiver, E2EStatus, protect
from hil.can.ecu_process import EcuProcess

FRAMES = 12
CANDUMP_START_TIMEOUT_S = 60
PROBE_ID = 0x7F0  # not a frame of the DBC, and outside the ECU's receive filter


def sensor_frame_hex(db, counter: int, defl_m: float, acc_m_s2: float) -> str:
    data = db.encode_message("SensorFrame", {"SensorCRC": 0, "SensorCounter": 0,
                                             "SuspDefl": defl_m, "BodyAcc": acc_m_s2})
    return protect(0x100, data, counter).hex().upper()


@pytest.mark.bus
def test_cansend_drives_the_ecu_and_candump_shows_its_frames(can_iface, ecu_binary, tmp_path):
    db = load_database()
    with EcuProcess(can_iface, log_path=tmp_path / "ecu.log", binary=ecu_binary,
                    timeout_ms=60_000):
        # Line-buffered, so that the probe shows as soon as candump has it. The probe's id is
        # outside the ECU's receive filter: it tells that candump listens before the first
        # sensor frame goes out (a cold TCG VM can take seconds to start it).
        dump = subprocess.Popen(["stdbuf", "-oL", "candump", "-L",
                                 f"{can_iface},200:7FF,300:7FF,{PROBE_ID:03X}:7FF"],
                                stdout=subprocess.PIPE, text=True)
        lines: queue.Queue[str] = queue.Queue()
        reader = threading.Thread(target=lambda: [lines.put(line) for line in dump.stdout],
                                  daemon=True)
        reader.start()
        seen: list[str] = []
        try:
            deadline = time.monotonic() + CANDUMP_START_TIMEOUT_S
            while not any(f" {PROBE_ID:03X}#" in line for line in seen):
                assert dump.poll() is None, "candump exited at start"
                assert time.monotonic() < deadline, \
                    f"candump showed no probe frame within {CANDUMP_START_TIMEOUT_S} s"
                subprocess.run(["cansend", can_iface, f"{PROBE_ID:03X}#00"], check=True)
                try:
                    seen.append(lines.get(timeout=0.2))
                except queue.Empty:
                    pass
            for k in range(FRAMES):
                subprocess.run(["cansend", can_iface,
                                f"100#{sensor_frame_hex(db, k % 15, 0.005 * k, -1.5)}"],
                               check=True)
            time.sleep(1.0)  # the last ForceCmd, on a slow VM
        finally:
            dump.terminate()
            dump.wait(timeout=5)
            reader.join(timeout=5)
    while not lines.empty():
        seen.append(lines.get())
    out = "".join(line for line in seen if f" {PROBE_ID:03X}#" not in line)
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
