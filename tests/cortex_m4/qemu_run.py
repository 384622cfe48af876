"""Run a semihosting image on QEMU's mps2-an386 (Cortex-M4F) with a timeout guard.

The image reads its arguments with SYS_GET_CMDLINE and ends the emulation itself with
SYS_EXIT_EXTENDED, whose status becomes QEMU's exit status. A run that does not end within the
timeout is killed and reported as such.
"""

from __future__ import annotations

import shutil
import subprocess
from dataclasses import dataclass

INSTALL_HINT = "apt-get install qemu-system-arm gcc-arm-none-eabi libnewlib-arm-none-eabi"


class QemuError(RuntimeError):
    """QEMU is missing, or the command line cannot be passed to the target."""


@dataclass(frozen=True)
class QemuResult:
    returncode: int | None  # None: killed by the timeout guard
    stdout: str
    stderr: str


def find_qemu(name: str) -> str:
    """Path of the QEMU binary ``name``; QemuError naming the Debian packages when it is absent."""
    path = shutil.which(name)
    if path is None:
        raise QemuError(f"{name} not found; install it with: {INSTALL_HINT}")
    return path


def qemu_command(qemu: str, elf: str, args: list[str], extra: list[str] | None = None) -> list[str]:
    """The QEMU command line running ``elf`` with semihosting arguments ``args``.

    QEMU separates ``-semihosting-config`` options with commas and the target splits its command
    line at spaces, so neither may occur in an argument.
    """
    for arg in args:
        if "," in arg or " " in arg or not arg:
            raise QemuError(f"semihosting argument {arg!r}: must be non-empty, without ',' or ' '")
    config = ",".join(["enable=on", "target=native"] + [f"arg={a}" for a in args])
    return [qemu, "-M", "mps2-an386", "-cpu", "cortex-m4", "-nographic", "-monitor", "none",
            "-serial", "none", "-semihosting-config", config, *(extra or []), "-kernel", elf]


def run_qemu(qemu: str, elf: str, args: list[str], timeout_s: float,
             extra: list[str] | None = None) -> QemuResult:
    """Run the image to its semihosting exit, or kill it after ``timeout_s`` seconds."""
    if timeout_s <= 0:
        raise QemuError(f"timeout: must be positive, got {timeout_s}")
    command = qemu_command(qemu, elf, args, extra)
    try:
        done = subprocess.run(command, capture_output=True, text=True, timeout=timeout_s,
                              check=False)
    except subprocess.TimeoutExpired as expired:
        return QemuResult(None, _text(expired.stdout), _text(expired.stderr))
    return QemuResult(done.returncode, done.stdout, done.stderr)


def _text(data: bytes | str | None) -> str:
    if data is None:
        return ""
    return data if isinstance(data, str) else data.decode(errors="replace")
