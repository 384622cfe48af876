"""Start and stop the Linux build of the firmware, ``build/firmware/suspension-ecu``.

CLI (docs/architecture.md): ``suspension-ecu --iface IFACE [--mode triggered|periodic]
[--timeout-ms N] [--tables one|scheduled]``; it exits 0 on SIGTERM, 2 on bad arguments and 3
when the interface is missing or down. :class:`EcuProcess` starts it, waits until its CAN socket
is bound (it prints its banner, ``suspension-ecu: IFACE, … mode, …``, on stderr only after the
bind, so the first sensor frame is not lost), and on stop checks that it exited with 0.
"""

from __future__ import annotations

import os
import signal
import subprocess
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[2]
DEFAULT_BINARY = REPO / "build" / "firmware" / "suspension-ecu"
ECU_MODES = ("triggered", "periodic")
ECU_TABLES = ("one", "scheduled")  # the one controller table, or the load-scheduled tables
READY_TIMEOUT_S = 60.0      # generous: a cold TCG VM can take seconds to exec a binary
STOP_TIMEOUT_S = 5.0


class EcuProcessError(RuntimeError):
    """The ECU could not be started, died, or did not exit cleanly; the message has its output."""


class EcuProcess:
    """One running ``suspension-ecu``; use as a context manager or call :meth:`start`/:meth:`stop`.

    Parameters
    ----------
    iface : SocketCAN interface (must exist and be up).
    log_path : file that receives the ECU's stdout and stderr.
    mode : ``"triggered"`` (one step per sensor frame, the bench's lock-step) or ``"periodic"``.
    timeout_ms : the ECU's sensor-silence timeout; None keeps the firmware's default.
    tables : ``"one"`` (the one controller table) or ``"scheduled"`` (the load-scheduled tables).
    binary : the executable.
    """

    def __init__(self, iface: str, *, log_path: Path, mode: str = "triggered",
                 timeout_ms: int | None = None, tables: str = "one",
                 binary: Path = DEFAULT_BINARY):
        if mode not in ECU_MODES:
            raise ValueError(f"ECU mode must be one of {', '.join(ECU_MODES)}, got {mode!r}")
        if tables not in ECU_TABLES:
            raise ValueError(f"ECU tables must be one of {', '.join(ECU_TABLES)}, got {tables!r}")
        if timeout_ms is not None and not (isinstance(timeout_ms, int) and timeout_ms > 0):
            raise ValueError(f"ECU timeout_ms must be a positive integer, got {timeout_ms!r}")
        self.binary = Path(binary)
        self.argv = [str(self.binary), "--iface", iface, "--mode", mode]
        if timeout_ms is not None:
            self.argv += ["--timeout-ms", str(timeout_ms)]
        if tables != "one":
            self.argv += ["--tables", tables]
        self.iface = iface
        self.log_path = Path(log_path)
        self.proc: subprocess.Popen | None = None
        self.returncode: int | None = None

    def output(self, tail_lines: int = 20) -> str:
        """The last lines the ECU printed."""
        try:
            lines = self.log_path.read_text(errors="replace").splitlines()
        except OSError:
            return ""
        return "\n".join(lines[-tail_lines:])

    def _died(self, what: str) -> EcuProcessError:
        return EcuProcessError(f"{self.binary.name} {what} (exit code {self.returncode}); "
                               f"command: {' '.join(self.argv)}; output:\n{self.output()}")

    def start(self) -> EcuProcess:
        """Start the ECU and return once its socket listens on the interface (or it failed)."""
        if not self.binary.is_file() or not os.access(self.binary, os.X_OK):
            raise EcuProcessError(f"firmware binary {self.binary} does not exist or is not "
                                  f"executable; build it with `make firmware`")
        self.log_path.parent.mkdir(parents=True, exist_ok=True)
        banner = f"suspension-ecu: {self.iface}, "
        with open(self.log_path, "wb") as log:
            self.proc = subprocess.Popen(self.argv, stdout=log, stderr=subprocess.STDOUT,
                                         stdin=subprocess.DEVNULL)
        deadline = time.monotonic() + READY_TIMEOUT_S
        while True:
            self.returncode = self.proc.poll()
            if self.returncode is not None:
                self.proc = None
                raise self._died("exited at start")
            if any(line.startswith(banner) for line in self.output().splitlines()):
                return self
            if time.monotonic() > deadline:
                self.stop(check=False)
                raise EcuProcessError(f"{self.binary.name} did not open a CAN socket on "
                                      f"{self.iface} within {READY_TIMEOUT_S:.0f} s (no banner "
                                      f"'{banner}…'); output:\n{self.output()}")
            time.sleep(0.005)

    def running(self) -> bool:
        """True while the process is alive."""
        return self.proc is not None and self.proc.poll() is None

    def stop(self, *, check: bool = True) -> int:
        """SIGTERM the ECU, wait for it, and (``check``) raise unless it exited with 0 by itself."""
        if self.proc is None:
            if check and self.returncode not in (None, 0):
                raise self._died("had exited")
            return self.returncode or 0
        died_early = self.proc.poll() is not None
        if not died_early:
            self.proc.send_signal(signal.SIGTERM)
        try:
            self.returncode = self.proc.wait(timeout=STOP_TIMEOUT_S)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            self.returncode = self.proc.wait()
            self.proc = None
            if check:
                raise self._died(f"ignored SIGTERM for {STOP_TIMEOUT_S:.0f} s and was "
                                 "killed") from None
            return self.returncode
        self.proc = None
        if check and died_early:
            raise self._died("died while the bench was running")
        if check and self.returncode != 0:
            raise self._died("did not exit cleanly on SIGTERM")
        return self.returncode

    def __enter__(self) -> EcuProcess:
        return self.start()

    def __exit__(self, exc_type, exc, tb) -> None:
        # An exception already on its way out wins; only a clean body checks the exit code.
        self.stop(check=exc_type is None)
