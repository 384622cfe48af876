"""Run a command inside one virtme-ng VM whose kernel has vcan, for hosts without SocketCAN.

The VM boots the newest ``/boot/vmlinuz-*`` with QEMU (TCG: KVM hangs on the machines this was
built on; ``HIL_VM_KVM=1`` allows it), sees the host's file system read-only and the repository
read-write (so results land in ``build/`` on the host), loads ``vcan``, brings ``vcan0`` up and
runs the command as root from the repository root with ``.venv/bin`` on ``PATH``.

The guest writes the command's exit code to a file in the repository; the host reads it back,
so the code reaches the caller even if virtme-ng does not pass it on.
"""

from __future__ import annotations

import compileall
import os
import re
import shlex
import shutil
import subprocess
import sys
import sysconfig
import tempfile
import threading
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
VENV_BIN = REPO / ".venv" / "bin"
VM_WORK = REPO / "build" / "vm"
GUEST_IFACE = "vcan0"
# Set to 1 in the guest when the host's console is a terminal (the guest's never is).
TERMINAL_ENV = "HIL_TERMINAL"
# Exit code of the guest script when vcan0 cannot be made (distinct from pytest's and make's).
VCAN_SETUP_FAILED = 90
# Drivers udev would load for the emulated q35 machine (the same under TCG on any host): none is
# needed for vcan, and with them udev took 20 s of a 30 s boot over 9p under TCG (5.6 s without).
UNUSED_MODULES = (
    "kvm_amd", "kvm_intel", "kvm", "ccp", "irqbypass", "crct10dif_pclmul", "crc32_pclmul",
    "crc32c_intel", "ghash_clmulni_intel", "sha512_ssse3", "sha256_ssse3", "sha1_ssse3", "sr_mod",
    "cdrom", "sg", "iTCO_wdt", "intel_pmc_bxt", "iTCO_vendor_support", "aesni_intel", "ahci",
    "libahci", "libata", "evdev", "i6300esb", "psmouse", "i2c_i801", "pcspkr", "serio_raw",
    "lpc_ich", "button")
# The repository's packages the guest imports. The guest writes no bytecode
# (PYTHONDONTWRITEBYTECODE in its environment), so each guest process compiled every module that
# had no current .pyc from the host in the emulated CPU: 8 s of the bus tests' 80 s collection.
GUEST_PACKAGES = ("codegen", "hil", "bench", "report")
INSTALL_HINT = (
    "install QEMU and a kernel with vcan (Debian: apt-get install -y qemu-system-x86 "
    "linux-image-amd64) and virtme-ng (make venv installs it), or give the host a vcan "
    "interface (modprobe vcan; ip link add dev vcan0 type vcan; ip link set up vcan0)"
)


class VmUnavailable(RuntimeError):
    """No VM can be booted here; the message names what is missing and what to install."""


def _version_key(kernel: Path) -> tuple:
    """Sort key of ``vmlinuz-6.1.0-58-amd64``: the numbers in the release, compared as numbers."""
    return tuple(int(n) for n in re.findall(r"\d+", kernel.name.removeprefix("vmlinuz-")))


def newest_kernel(boot: Path = Path("/boot")) -> Path:
    """The ``vmlinuz-*`` in ``boot`` with the highest release number; VmUnavailable if none."""
    kernels = sorted(boot.glob("vmlinuz-*"), key=_version_key)
    if not kernels:
        raise VmUnavailable(f"no kernel image {boot}/vmlinuz-* to boot; {INSTALL_HINT}")
    return kernels[-1]


def _vng() -> str | None:
    """Path of the ``vng`` launcher: the repository's venv first, then PATH."""
    local = VENV_BIN / "vng"
    return str(local) if os.access(local, os.X_OK) else shutil.which("vng")


def vm_problem() -> str | None:
    """Why no VM can boot here (a sentence with the fix), or None when all is present."""
    if _vng() is None:
        return f"virtme-ng (vng) not found in {VENV_BIN} or on PATH; {INSTALL_HINT}"
    if shutil.which("qemu-system-x86_64") is None:
        return f"qemu-system-x86_64 not found on PATH; {INSTALL_HINT}"
    try:
        kernel = newest_kernel()
    except VmUnavailable as exc:
        return str(exc)
    if not os.access(kernel, os.R_OK):
        return f"kernel image {kernel} is not readable by this user; run as root or {INSTALL_HINT}"
    release = kernel.name.removeprefix("vmlinuz-")
    if not any((Path("/lib/modules") / release).glob("kernel/drivers/net/can/vcan.ko*")):
        return f"kernel {release} has no vcan module under /lib/modules/{release}; {INSTALL_HINT}"
    return None


def _cached_trees() -> list[tuple[str, Path]]:
    """(9p mount tag, directory) of the read-only trees the guest mounts again with its page cache
    on: the venv and the standard library, which every Python start in the guest reads."""
    trees = [REPO / ".venv", Path(sysconfig.get_paths()["stdlib"])]
    return [(f"hilro{i}", tree) for i, tree in enumerate(trees) if tree.is_dir()]


def _guest_script(command: list[str], rc_file: Path, env: dict[str, str]) -> str:
    """Shell script the guest runs: make vcan0, run ``command``, record its exit code."""
    exports = " ".join(f"{k}={shlex.quote(v)}" for k, v in sorted(env.items()))
    rc = shlex.quote(str(rc_file))
    mounts = [f"mount -t 9p -o trans=virtio,version=9p2000.L,ro,cache=loose,msize=512000 {tag} "
              f"{shlex.quote(str(tree))} 2>/dev/null || echo 'vm: {tree} stays uncached' >&2"
              for tag, tree in _cached_trees()]
    return "\n".join([
        "#!/bin/sh",
        *mounts,
        f"if ! {{ modprobe vcan && ip link add dev {GUEST_IFACE} type vcan"
        f" && ip link set up {GUEST_IFACE}; }}; then",
        f"  echo 'vm: could not create {GUEST_IFACE} in the guest' >&2",
        f"  echo {VCAN_SETUP_FAILED} > {rc}; exit {VCAN_SETUP_FAILED}",
        "fi",
        f"cd {shlex.quote(str(REPO))} || exit 91",
        f"export {exports}",
        shlex.join(command),
        "rc=$?",
        f"echo $rc > {rc}",
        "exit $rc",
        "",
    ])


def _relay(pipe) -> None:
    """Copy the VM's console output to our stdout as it comes."""
    out = sys.stdout.buffer
    for chunk in iter(lambda: pipe.read1(65536), b""):
        out.write(chunk)
        out.flush()


def vm_cpus() -> int:
    """The guest's virtual CPUs: ``HIL_VM_CPUS`` (a positive whole number), else 2. ``make test``
    gives its bus session one, so that the host suites beside it have the other core."""
    text = os.environ.get("HIL_VM_CPUS", "2")
    if not text.isdigit() or int(text) < 1:
        raise VmUnavailable(f"HIL_VM_CPUS: a positive whole number of virtual CPUs, got {text!r}")
    return int(text)


def vng_command(script: Path, cpus: int) -> list[str]:
    """The ``vng`` command line that boots the VM with ``cpus`` virtual CPUs and runs
    ``sh script`` in it.

    9p for every tree (``--force-9p``: the same on every host, and no wait for a virtiofsd that
    cannot start), the drivers the bus does not need kept out (UNUSED_MODULES), one extra
    read-only 9p export per cached tree (:func:`_cached_trees`).
    """
    fsdevs = " ".join(
        f"-fsdev local,id={tag},path={tree},security_model=none,readonly=on,multidevs=remap "
        f"-device virtio-9p-pci,fsdev={tag},mount_tag={tag}" for tag, tree in _cached_trees())
    vng = [_vng(), "--run", str(newest_kernel()), "--user", "root", "--cpus", str(cpus),
           "--force-9p", "--append", "modprobe.blacklist=" + ",".join(UNUSED_MODULES),
           f"--qemu-opts={fsdevs}", "--memory", "2G", "--rwdir", str(REPO), "--cwd", str(REPO),
           "--exec", f"sh {shlex.quote(str(script))}"]
    if os.environ.get("HIL_VM_KVM") != "1":
        vng.insert(3, "--disable-kvm")
    return vng


def compile_sources(root: Path = REPO, packages: tuple[str, ...] = GUEST_PACKAGES) -> None:
    """Write the current .pyc of every module of ``packages`` under ``root``, on the host.

    Whatever PYTHONDONTWRITEBYTECODE says (compileall writes them), so the guest reads compiled
    modules; a module that does not compile is left to fail in the guest, with its traceback.
    """
    for name in packages:
        if (root / name).is_dir():
            compileall.compile_dir(root / name, quiet=2, workers=1)


def run_in_vm(command: list[str], *, timeout_s: float = 3600.0,
              env: dict[str, str] | None = None) -> int:
    """Boot one VM with ``vcan0`` up, run ``command`` in the repository root, return its exit code.

    Parameters
    ----------
    command : argv of the command to run in the guest (looked up on the guest's PATH, which starts
        with the repository's ``.venv/bin``).
    timeout_s : wall-clock limit for boot and command; on expiry the VM is killed and
        TimeoutError raised.
    env : extra environment variables for the command, on top of the host's ``HIL_*`` ones
        (``PYTHONPATH`` is the repository already).

    Raises
    ------
    VmUnavailable : when no VM can be booted here (the message says what to install), or when the
        guest never reached the end of the script (no exit code written back).
    """
    if not command:
        raise ValueError("run_in_vm: command is empty")
    problem = vm_problem()
    if problem is not None:
        raise VmUnavailable(problem)
    cpus = vm_cpus()  # a bad HIL_VM_CPUS is refused before anything is written
    VM_WORK.mkdir(parents=True, exist_ok=True)
    compile_sources()
    # The host's HIL_* settings (e.g. HIL_ECU_BINARY) reach the guest; the rest is fixed.
    forwarded = {k: v for k, v in os.environ.items() if k.startswith("HIL_")}
    guest_env = {"PATH": f"{VENV_BIN}:/usr/local/sbin:/usr/local/bin:/usr/sbin:/usr/bin:/sbin:/bin",
                 "PYTHONPATH": str(REPO), "HOME": "/root", "PYTHONDONTWRITEBYTECODE": "1",
                 **forwarded, **(env or {}), "HIL_IN_VM": "1",
                 TERMINAL_ENV: "1" if sys.stdout.isatty() else "0"}
    with tempfile.TemporaryDirectory(dir=VM_WORK, prefix="run-") as work:
        rc_file = Path(work) / "rc"
        script = Path(work) / "guest.sh"
        script.write_text(_guest_script(command, rc_file, guest_env))
        vng = vng_command(script, cpus)
        host_env = {**os.environ, "PATH": f"{VENV_BIN}:{os.environ.get('PATH', '/usr/bin:/bin')}"}
        # QEMU opens the console files with O_TRUNC: handed a redirected stdout it would wipe
        # what the caller wrote there before, so the guest's output comes through a pipe.
        proc = subprocess.Popen(vng, env=host_env, stdin=subprocess.DEVNULL,
                                stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                                start_new_session=True)
        relay = threading.Thread(target=_relay, args=(proc.stdout,), daemon=True)
        relay.start()
        try:
            vng_rc = proc.wait(timeout=timeout_s)
            relay.join(5.0)
        except subprocess.TimeoutExpired:
            os.killpg(proc.pid, 9)
            proc.wait()
            raise TimeoutError(f"VM did not finish within {timeout_s:.0f} s; killed") from None
        except BaseException:
            os.killpg(proc.pid, 9)
            proc.wait()
            raise
        if not rc_file.exists():
            raise VmUnavailable(f"the VM exited ({vng} returned {vng_rc}) without running the "
                                f"command to the end; see the console output above")
        return int(rc_file.read_text().strip())


def with_option(argv: list[str], option: str, value: str, hint: str = "") -> list[str]:
    """``argv`` with any ``option X`` / ``option=X`` replaced by one ``option value`` at the end;
    ValueError (``hint`` appended) when ``option`` ends ``argv`` without its value."""
    out, skip = [], False
    for i, arg in enumerate(argv):
        if skip:
            skip = False
        elif arg == option:
            if i + 1 >= len(argv):
                raise ValueError(f"{option} needs a value{hint}")
            skip = True
        elif not arg.startswith(option + "="):
            out.append(arg)
    return [*out, option, value]


def with_bus(argv: list[str], iface: str) -> list[str]:
    """``argv`` with any ``--bus X`` / ``--bus=X`` replaced by one ``--bus iface`` at the end."""
    return with_option(argv, "--bus", iface, " (auto, vcan0, an interface name or vm)")


def reexec_in_vm(argv: list[str]) -> int:
    """Run ``python -m hil <argv>`` (its ``--bus`` set to vcan0) inside one VM; its exit code."""
    return run_in_vm([sys.executable, "-m", "hil", *with_bus(argv, GUEST_IFACE)])
