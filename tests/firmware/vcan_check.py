"""The Linux ECU over a real SocketCAN bus, driven with can-utils (run inside a VM with vcan0).

``make test-firmware-vcan`` runs it through ``python -m hil.can.interface`` (the host's vcan if it
has one,
else a virtme-ng VM with vcan0). It
starts build/firmware/suspension-ecu, feeds it frames with ``cansend``, records the bus with
``candump`` and checks what the ECU sent; frames are built with cantools and the bench's E2E
(hil.can.e2e), so this also checks that both sides agree on the protocol. Prints ``N passed,
N failed`` and exits 1 on any failure.
"""

from __future__ import annotations

import argparse
import os
import select
import signal
import subprocess
import sys
import time
from pathlib import Path

from codegen.inputs.protocol import load_database
from hil.can.e2e import E2EReceiver, E2EStatus, protect

ROOT = Path(__file__).resolve().parents[2]
DBC = load_database()
TIMEOUT_MS = 3000  # above the time cansend takes to start under TCG
SENSOR, FORCE, STATUS = (DBC.get_message_by_name(n) for n in ("SensorFrame", "ForceCmd",
                                                               "EcuStatus"))


def sensor_hex(counter: int, defl_raw: int, acc_raw: int, corrupt: bool = False) -> str:
    """cansend argument for one SensorFrame (raw signal counts)."""
    data = SENSOR.encode({"SensorCRC": 0, "SensorCounter": 0, "SuspDefl": defl_raw,
                          "BodyAcc": acc_raw}, scaling=False)
    frame = bytearray(protect(SENSOR.frame_id, data, counter))
    if corrupt:
        frame[0] ^= 0xFF
    return f"{SENSOR.frame_id:03X}#{frame.hex().upper()}"


def parse_candump(text: str) -> list[tuple[int, bytes]]:
    """(id, data) of every frame in ``candump -L`` output: ``(ts) iface ID#DATA``."""
    frames = []
    for line in text.splitlines():
        parts = line.split()
        if len(parts) == 3 and "#" in parts[2]:
            ident, data = parts[2].split("#", 1)
            frames.append((int(ident, 16), bytes.fromhex(data)))
    return frames


class Checks:
    """Named pass/fail results with the summary line CI reads."""

    def __init__(self) -> None:
        self.passed = self.failed = 0

    def check(self, name: str, ok: bool, detail: str = "") -> None:
        print(f"{'ok  ' if ok else 'FAIL'} {name}{'' if ok else ': ' + detail}", flush=True)
        if ok:
            self.passed += 1
        else:
            self.failed += 1


def start(ecu: Path, iface: str, *args: str) -> subprocess.Popen:
    """Start the ECU and wait for its start-up line (printed once the socket is bound)."""
    proc = subprocess.Popen([str(ecu), "--iface", iface, *args], stderr=subprocess.PIPE, text=True)
    ready, _, _ = select.select([proc.stderr], [], [], 20.0)
    line = proc.stderr.readline() if ready else ""
    if "mode" not in line:
        proc.kill()
        raise RuntimeError(f"the ECU did not start: {line!r}")
    return proc


def stop(proc: subprocess.Popen) -> tuple[int, str]:
    proc.send_signal(signal.SIGTERM)
    _, err = proc.communicate(timeout=5)
    return proc.returncode, err


def triggered_run(ecu: Path, iface: str, c: Checks) -> None:
    dump = subprocess.Popen(["candump", "-L", iface], stdout=subprocess.PIPE, text=True)
    time.sleep(1.0)  # candump is listening
    proc = start(ecu, iface, "--timeout-ms", str(TIMEOUT_MS))
    sent = []
    for k in range(25):
        corrupt = k == 12
        subprocess.run(["cansend", iface, sensor_hex(k % 15, 100 * k, -50 * k, corrupt)],
                       check=True)
        sent.append((k % 15, corrupt))
    time.sleep(1.5 * TIMEOUT_MS / 1000)  # the watchdog must report the silence
    code, err = stop(proc)
    dump.send_signal(signal.SIGINT)
    out, _ = dump.communicate(timeout=5)
    frames = parse_candump(out)
    forces = [d for i, d in frames if i == FORCE.frame_id]
    statuses = [d for i, d in frames if i == STATUS.frame_id]
    c.check("SIGTERM exits 0", code == 0, f"exit {code}: {err}")
    c.check("one ForceCmd per SensorFrame", len(forces) == len(sent),
            f"{len(forces)} ForceCmd for {len(sent)} sensor frames")
    rx = E2EReceiver(FORCE.frame_id)
    statuses_e2e = [rx.check(d) for d in forces]
    c.check("ForceCmd E2E in sequence", statuses_e2e[0] == E2EStatus.INITIAL and
            all(s == E2EStatus.OK for s in statuses_e2e[1:]), str(statuses_e2e))
    echoes = [FORCE.decode(d)["SensorCounterEcho"] for d in forces]
    c.check("SensorCounterEcho pairs the frames", echoes == [k for k, _ in sent], str(echoes))
    limit = 15000
    raw = [FORCE.decode(d, scaling=False)["Force"] for d in forces]
    c.check("force within +-Fmax", all(abs(f) <= limit for f in raw), str(raw))
    decoded = [STATUS.decode(d, decode_choices=False) for d in statuses]
    c.check("EcuStatus every 10 steps, then one for the silence", len(decoded) == 3,
            f"{len(decoded)} status frames")
    if len(decoded) == 3:
        c.check("status counts the corrupted frame as rejected, not missed",
                decoded[1]["RejectedFrames"] == 1 and decoded[1]["MissedFrames"] == 0,
                str(decoded[1]))
        last = decoded[2]
        c.check("silence -> FAILSAFE with sensor-timeout flag",
                last["EcuMode"] == 2 and int(last["FaultFlags"]) & 0x01 == 0x01, str(last))


def periodic_run(ecu: Path, iface: str, c: Checks) -> None:
    dump = subprocess.Popen(["candump", "-L", iface], stdout=subprocess.PIPE, text=True)
    time.sleep(1.0)  # candump is listening
    proc = start(ecu, iface, "--mode", "periodic")
    for k in range(5):
        subprocess.run(["cansend", iface, sensor_hex(k, 0, 0)], check=True)
    time.sleep(0.5)
    code, err = stop(proc)
    dump.send_signal(signal.SIGINT)
    out, _ = dump.communicate(timeout=5)
    forces = [d for i, d in parse_candump(out) if i == FORCE.frame_id]
    c.check("periodic: SIGTERM exits 0", code == 0, f"exit {code}: {err}")
    c.check("periodic: a ForceCmd every period", len(forces) > 100,
            f"{len(forces)} ForceCmd in ~0.8 s")


def interface_down(ecu: Path, iface: str, c: Checks) -> None:
    # Down and up again while running is bus silence: the ECU stays and answers afterwards.
    proc = start(ecu, iface)
    subprocess.run(["ip", "link", "set", "down", iface], check=True)
    time.sleep(0.5)
    alive = proc.poll() is None
    subprocess.run(["ip", "link", "set", "up", iface], check=True)
    dump = subprocess.Popen(["candump", "-L", iface], stdout=subprocess.PIPE, text=True)
    time.sleep(1.0)  # candump is listening
    subprocess.run(["cansend", iface, sensor_hex(0, 0, 0)], check=True)
    time.sleep(0.5)
    code, err = stop(proc) if proc.poll() is None else (proc.returncode, proc.communicate()[1])
    dump.send_signal(signal.SIGINT)
    out, _ = dump.communicate(timeout=5)
    answered = any(i == FORCE.frame_id for i, _ in parse_candump(out))
    c.check("interface down and up while running -> keeps running, answers again, exit 0",
            alive and answered and code == 0, f"alive {alive}, answered {answered}, exit {code}: "
            f"{err}")
    # Removed while running: the socket is gone for good -> exit 3 naming it.
    spare = "vcanspare"
    subprocess.run(["ip", "link", "add", "dev", spare, "type", "vcan"], check=True)
    subprocess.run(["ip", "link", "set", "up", spare], check=True)
    proc = start(ecu, spare)
    subprocess.run(["ip", "link", "delete", "dev", spare], check=True)
    try:
        _, err = proc.communicate(timeout=10)
    except subprocess.TimeoutExpired:
        proc.kill()
        _, err = proc.communicate()
    c.check("interface removed while running -> exit 3",
            proc.returncode == 3 and f"interface {spare} failed" in err,
            f"exit {proc.returncode}: {err}")
    subprocess.run(["ip", "link", "set", "down", iface], check=True)
    result = subprocess.run([str(ecu), "--iface", iface], capture_output=True, text=True,
                            timeout=5)
    subprocess.run(["ip", "link", "set", "up", iface], check=True)
    c.check("interface down -> exit 3 naming it",
            result.returncode == 3 and f"{iface} is down" in result.stderr,
            f"exit {result.returncode}: {result.stderr}")


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--ecu", type=Path, default=ROOT / "build" / "firmware" / "suspension-ecu")
    parser.add_argument("--iface", default=os.environ.get("HIL_BUS_IFACE", "vcan0"))
    args = parser.parse_args()
    c = Checks()
    triggered_run(args.ecu, args.iface, c)
    periodic_run(args.ecu, args.iface, c)
    interface_down(args.ecu, args.iface, c)
    print(f"{c.passed} passed, {c.failed} failed")
    return 0 if c.failed == 0 else 1


if __name__ == "__main__":
    sys.exit(main())
