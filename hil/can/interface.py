"""Which SocketCAN interface the bench uses: one here, one made here, or a VM's.

``python -m hil.can.interface [--vm] -- COMMAND...`` runs COMMAND where a SocketCAN bus exists:
the host's vcan when it has (or can make) one, else inside one virtme-ng VM (:mod:`hil.vm`).
"""

from __future__ import annotations

import argparse
import atexit
import os
import shutil
import subprocess
import sys
from pathlib import Path

from hil import vm
from hil.vm import INSTALL_HINT, vm_problem

SYS_NET = Path("/sys/class/net")
ARPHRD_CAN = 280
IFF_UP = 0x1
DEFAULT_VCAN = "vcan0"


class BusError(RuntimeError):
    """No usable CAN interface, or a named one is missing or down; the message says what to do."""




def can_interfaces() -> dict[str, bool]:
    """SocketCAN interfaces of this network namespace: name -> administratively up."""
    found = {}
    for dev in sorted(SYS_NET.iterdir()) if SYS_NET.is_dir() else ():
        try:
            if int((dev / "type").read_text()) != ARPHRD_CAN:
                continue
            found[dev.name] = bool(int((dev / "flags").read_text(), 16) & IFF_UP)
        except (OSError, ValueError):
            continue
    return found


def _ip(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run(["ip", *args], capture_output=True, text=True, check=False)


def _delete_vcan(name: str) -> None:
    _ip("link", "delete", "dev", name)


def create_vcan(name: str = DEFAULT_VCAN) -> str | None:
    """Create (unless it exists) and bring up vcan ``name``.

    Returns None on success, else a sentence saying why not. An interface made here is deleted
    again at exit.
    """
    if shutil.which("ip") is None:
        return "the `ip` command (iproute2) is not installed"
    if name not in can_interfaces():  # it may exist and be down: then only bring it up
        if shutil.which("modprobe") is not None:
            subprocess.run(["modprobe", "vcan"], capture_output=True, check=False)
        added = _ip("link", "add", "dev", name, "type", "vcan")
        if added.returncode != 0:
            return f"`ip link add dev {name} type vcan` failed: {added.stderr.strip()}"
        atexit.register(_delete_vcan, name)
    up = _ip("link", "set", "up", name)
    if up.returncode != 0:
        return f"`ip link set up {name}` failed: {up.stderr.strip()}"
    return None


def resolve_bus(choice: str) -> str:
    """Turn ``--bus`` into an interface usable in this process, or ``"vm"``.

    ``auto``: an up CAN interface here (vcan0 first), else a vcan0 made here, else ``"vm"`` when a
    VM can boot. ``vm``: ``"vm"`` if a VM can boot. Any other value names an interface that must
    exist and be up. Raises BusError with the fix when the choice cannot be met.
    """
    if not choice:
        raise BusError("--bus: empty value; use auto, vm or an interface name such as vcan0")
    present = can_interfaces()
    if choice == "vm":
        problem = vm_problem()
        if problem is not None:
            raise BusError(f"--bus vm: no VM can be booted here: {problem}")
        return "vm"
    if choice != "auto":
        if choice not in present:
            listed = ", ".join(present) or "none"
            raise BusError(f"--bus {choice}: no CAN interface named {choice!r} here (CAN "
                           f"interfaces: {listed}); create it with `ip link add dev {choice} type "
                           f"vcan && ip link set up {choice}`, or use --bus auto or --bus vm")
        if not present[choice]:
            raise BusError(f"--bus {choice}: interface {choice} is down; "
                           f"`ip link set up {choice}`")
        return choice
    up = [name for name, is_up in present.items() if is_up]
    for preferred in (DEFAULT_VCAN, *sorted(n for n in up if n.startswith("vcan")), *up):
        if preferred in up:
            return preferred
    host_problem = create_vcan(DEFAULT_VCAN)
    if host_problem is None:
        return DEFAULT_VCAN
    problem = vm_problem()
    if problem is None:
        return "vm"
    raise BusError(f"--bus auto: no CAN bus here ({host_problem}) and no VM ({problem}). "
                   f"To fix: {INSTALL_HINT}")


def main(argv: list[str] | None = None) -> int:
    """``python -m hil.can.interface [--vm] -- COMMAND...``: run COMMAND where SocketCAN exists.

    On the host when it has (or can make) a vcan interface, named to the command in
    ``$HIL_BUS_IFACE``; otherwise, or with ``--vm``, inside one VM on vcan0. The command sees
    ``HIL_REQUIRE_BUS=1`` (bus tests then fail instead of skipping). Exit code: the command's;
    1 when neither a host bus nor a VM is possible (the message says what to install).
    """
    p = argparse.ArgumentParser(prog="python -m hil.can.interface",
                                description=main.__doc__.split("\n")[0])
    p.add_argument("--vm", action="store_true", help="use the VM even if the host has a bus")
    p.add_argument("--timeout", type=float, default=3600.0, metavar="S",
                   help="limit for boot and command (default: %(default)s s)")
    p.add_argument("command", nargs=argparse.REMAINDER, help="the command, after --")
    args = p.parse_args(argv)
    command = args.command[1:] if args.command[:1] == ["--"] else args.command
    if not command:
        p.error("no command given (python -m hil.can.interface -- COMMAND ...)")
    env = {"HIL_REQUIRE_BUS": "1"}
    try:
        if not args.vm:
            iface = resolve_bus("auto")
            if iface != "vm":
                print(f"python -m hil.can.interface: host interface {iface}", file=sys.stderr)
                host_env = {**os.environ, **env, "HIL_BUS_IFACE": iface}
                return subprocess.run(command, env=host_env, check=False).returncode
        print("python -m hil.can.interface: no SocketCAN on the host; booting a VM",
              file=sys.stderr)
        return vm.run_in_vm(command, timeout_s=args.timeout, env=env)
    except (RuntimeError, TimeoutError) as exc:
        print(f"python -m hil.can.interface: {exc}", file=sys.stderr)
        return 1


if __name__ == "__main__":
    sys.exit(main())
