"""Command line and interface error paths of build/firmware/suspension-ecu (no CAN needed).

The binary comes from ``make firmware``; ``FW_ECU`` overrides its path. The bus behaviour itself
is covered by the C tests (mock HAL) and, over vcan0 in a VM, by ``make test-firmware-vcan``.
"""

from __future__ import annotations

import os
import subprocess
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
ECU = Path(os.environ.get("FW_ECU", ROOT / "build" / "firmware" / "suspension-ecu"))


def run(*args: str) -> subprocess.CompletedProcess:
    """Run the ECU with ``args``; fail (not skip) when it has not been built."""
    assert ECU.is_file(), f"{ECU} is missing: run `make firmware` first"
    return subprocess.run([str(ECU), *args], capture_output=True, text=True, timeout=10)


def test_help_exits_zero_and_documents_every_option():
    result = run("--help")
    assert result.returncode == 0
    for option in ("--iface", "--mode", "--timeout-ms", "--tables", "triggered", "periodic"):
        assert option in result.stdout


@pytest.mark.parametrize(
    ("args", "named"),
    [
        ((), "--iface"),
        (("--iface",), "--iface"),
        (("--iface", ""), "--iface"),
        (("--iface", "x" * 16), "--iface"),
        (("--iface", "vcan0", "--mode", "fast"), "--mode"),
        (("--iface", "vcan0", "--mode=Periodic"), "--mode"),
        (("--iface", "vcan0", "--timeout-ms", "0"), "--timeout-ms"),
        (("--iface", "vcan0", "--timeout-ms=-5"), "--timeout-ms"),
        (("--iface", "vcan0", "--timeout-ms", "12ms"), "--timeout-ms"),
        (("--iface", "vcan0", "--timeout-ms", "3600001"), "--timeout-ms"),
        (("--iface", "vcan0", "--tables", "three"), "--tables"),
        (("--iface", "vcan0", "--verbose"), "--verbose"),
        (("vcan0",), "vcan0"),
    ],
)
def test_bad_arguments_exit_2_naming_the_option(args, named):
    result = run(*args)
    assert result.returncode == 2
    assert named in result.stderr
    assert result.stdout == ""


def test_missing_interface_exits_3_naming_it():
    result = run("--iface", "nosuchcan7")
    assert result.returncode == 3
    assert "nosuchcan7" in result.stderr
    assert "does not exist" in result.stderr


def test_non_can_interface_exits_3_naming_it():
    result = run("--iface", "lo", "--mode", "periodic")
    assert result.returncode == 3
    assert "lo is not a CAN interface" in result.stderr
