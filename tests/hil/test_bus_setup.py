"""Choosing the bus, the VM's guest script and the ECU process manager (no SocketCAN needed)."""

from __future__ import annotations

import os
import subprocess
import sysconfig
import time
from pathlib import Path

import pytest

from codegen.inputs.protocol import DEFAULT_DBC, ProtocolError, load_database
from hil import vm
from hil.can import ecu_process, interface
from hil.can.ecu_process import EcuProcess, EcuProcessError
from hil.can.interface import BusError, resolve_bus


def fake_net(tmp_path: Path, devices: dict[str, tuple[int, int]]) -> Path:
    """A /sys/class/net look-alike: name -> (type, flags)."""
    root = tmp_path / "net"
    for name, (dev_type, flags) in devices.items():
        (root / name).mkdir(parents=True)
        (root / name / "type").write_text(f"{dev_type}\n")
        (root / name / "flags").write_text(f"{flags:#x}\n")
    return root


def test_can_interfaces_reads_type_and_up_flag(tmp_path, monkeypatch):
    monkeypatch.setattr(interface, "SYS_NET", fake_net(tmp_path, {
        "eth0": (1, 0x1003), "vcan0": (280, 0xc1), "vcan1": (280, 0x80), "can0": (280, 0x1)}))
    assert interface.can_interfaces() == {"can0": True, "vcan0": True, "vcan1": False}


def test_auto_prefers_an_up_vcan(tmp_path, monkeypatch):
    monkeypatch.setattr(interface, "SYS_NET",
                        fake_net(tmp_path, {"can0": (280, 1), "vcan3": (280, 1)}))
    assert resolve_bus("auto") == "vcan3"


def test_named_interface_missing_or_down(tmp_path, monkeypatch):
    monkeypatch.setattr(interface, "SYS_NET", fake_net(tmp_path, {"vcan1": (280, 0)}))
    with pytest.raises(BusError, match=r"--bus vcan0: no CAN interface named 'vcan0'.*ip link add"):
        resolve_bus("vcan0")
    with pytest.raises(BusError, match="vcan1 is down"):
        resolve_bus("vcan1")
    with pytest.raises(BusError, match="empty"):
        resolve_bus("")


def test_auto_falls_back_to_vm_then_says_what_to_install(tmp_path, monkeypatch):
    monkeypatch.setattr(interface, "SYS_NET", fake_net(tmp_path, {}))
    monkeypatch.setattr(interface, "create_vcan", lambda name: "no vcan module")
    monkeypatch.setattr(interface, "vm_problem", lambda: None)
    assert resolve_bus("auto") == "vm"
    monkeypatch.setattr(interface, "vm_problem", lambda: "qemu-system-x86_64 not found")
    with pytest.raises(BusError, match=r"no vcan module.*qemu-system-x86_64 not found.*apt-get"):
        resolve_bus("auto")
    with pytest.raises(BusError, match="--bus vm: no VM"):
        resolve_bus("vm")


def test_protocol_check_names_the_missing_frame_and_signal(tmp_path):
    dbc = DEFAULT_DBC.read_text()
    broken = tmp_path / "no_status.dbc"
    broken.write_text(dbc.replace(" EcuStatus: ", " EcuState: "))
    with pytest.raises(ProtocolError, match="no_status.dbc: frame EcuStatus is missing"):
        load_database(broken)
    renamed = tmp_path / "renamed.dbc"
    renamed.write_text(dbc.replace("SG_ SensorCounterEcho ", "SG_ Echo "))
    with pytest.raises(ProtocolError, match="ForceCmd has no signal SensorCounterEcho"):
        load_database(renamed)
    with pytest.raises(ProtocolError, match="absent.dbc: cannot read DBC"):
        load_database(tmp_path / "absent.dbc")


# ---- hil.vm ------------------------------------------------------------------------------------


def test_newest_kernel_compares_release_numbers(tmp_path):
    for name in ("vmlinuz-6.1.0-9-amd64", "vmlinuz-6.1.0-58-amd64", "vmlinuz-5.10.0-30-amd64"):
        (tmp_path / name).write_text("")
    assert vm.newest_kernel(tmp_path).name == "vmlinuz-6.1.0-58-amd64"
    with pytest.raises(vm.VmUnavailable, match="apt-get install"):
        vm.newest_kernel(tmp_path / "empty")


def test_vm_problem_names_the_missing_tool(monkeypatch, tmp_path):
    monkeypatch.setattr(vm, "VENV_BIN", tmp_path)
    monkeypatch.setattr(vm.shutil, "which", lambda name: None)
    assert "virtme-ng (vng) not found" in vm.vm_problem()
    monkeypatch.setattr(vm.shutil, "which", lambda name: None if "qemu" in name else "/bin/x")
    assert "qemu-system-x86_64 not found" in vm.vm_problem()


@pytest.mark.parametrize(("argv", "want"), [
    (["run", "--scenario", "bump"], ["run", "--scenario", "bump", "--bus", "vcan0"]),
    (["run", "--bus", "auto", "--seed", "3"], ["run", "--seed", "3", "--bus", "vcan0"]),
    (["demo", "--bus=vm"], ["demo", "--bus", "vcan0"]),
])
def test_with_bus(argv, want):
    assert vm.with_bus(argv, "vcan0") == want


def test_with_bus_needs_a_value():
    with pytest.raises(ValueError, match="--bus needs a value"):
        vm.with_bus(["run", "--bus"], "vcan0")


def stub_tools(tmp_path: Path, ip_rc: int, mount_rc: int = 0) -> dict[str, str]:
    """modprobe, ip and mount stand-ins (so the guest script runs on this host); ip exits
    ``ip_rc``, mount ``mount_rc`` after appending its arguments to ``tmp_path/mounts``."""
    stubs = tmp_path / "bin"
    stubs.mkdir()
    for tool, rc in (("modprobe", 0), ("ip", ip_rc)):
        (stubs / tool).write_text(f"#!/bin/sh\nexit {rc}\n")
        (stubs / tool).chmod(0o755)
    log = tmp_path / "mounts"
    (stubs / "mount").write_text(f'#!/bin/sh\necho "$*" >> {log}\nexit {mount_rc}\n')
    (stubs / "mount").chmod(0o755)
    return {**os.environ, "PATH": f"{stubs}:{os.environ['PATH']}"}


def test_guest_script_runs_the_command_and_records_its_exit_code(tmp_path):
    rc_file = tmp_path / "rc"
    script = tmp_path / "guest.sh"
    script.write_text(vm._guest_script(["sh", "-c", 'test "$HIL_X" = "a b" && exit 7'], rc_file,
                                       {"HIL_X": "a b"}))
    done = subprocess.run(["sh", str(script)], env=stub_tools(tmp_path, 0), check=False)
    assert done.returncode == 7 and rc_file.read_text().strip() == "7"


@pytest.mark.parametrize("mount_rc", [0, 32])
def test_guest_script_mounts_the_cached_trees_and_runs_without_them(tmp_path, mount_rc):
    """The venv and the standard library again, read-only with the guest's page cache on (in the
    VM each import's stat went to the host, 2-5 ms); a mount that fails leaves them uncached."""
    rc_file = tmp_path / "rc"
    script = tmp_path / "guest.sh"
    script.write_text(vm._guest_script(["true"], rc_file, {}))
    done = subprocess.run(["sh", str(script)], env=stub_tools(tmp_path, 0, mount_rc),
                          check=False, capture_output=True, text=True)
    assert done.returncode == 0 and rc_file.read_text().strip() == "0"
    trees = vm._cached_trees()
    assert [tree for _, tree in trees] == [vm.REPO / ".venv",
                                           Path(sysconfig.get_paths()["stdlib"])]
    mounts = (tmp_path / "mounts").read_text().splitlines()
    assert mounts == [f"-t 9p -o trans=virtio,version=9p2000.L,ro,cache=loose,msize=512000 "
                      f"{tag} {tree}" for tag, tree in trees]
    assert ("stays uncached" in done.stderr) == (mount_rc != 0)


def test_vng_command_exports_the_cached_trees_and_keeps_the_unused_drivers_out(monkeypatch):
    monkeypatch.delenv("HIL_VM_KVM", raising=False)
    monkeypatch.setenv("HIL_VM_CPUS", "1")
    monkeypatch.setattr(vm, "newest_kernel", lambda: Path("/boot/vmlinuz-6.1.0-1-amd64"))
    cmd = vm.vng_command(Path("/x/guest.sh"), vm.vm_cpus())
    assert cmd[cmd.index("--cpus") + 1] == "1" and "--force-9p" in cmd and "--disable-kvm" in cmd
    assert cmd[cmd.index("--append") + 1] == "modprobe.blacklist=" + ",".join(vm.UNUSED_MODULES)
    assert "vcan" not in vm.UNUSED_MODULES and "can_raw" not in vm.UNUSED_MODULES
    opts = next(a for a in cmd if a.startswith("--qemu-opts="))
    for tag, tree in vm._cached_trees():
        assert f"path={tree},security_model=none,readonly=on" in opts
        assert f"mount_tag={tag}" in opts
    assert cmd[-2:] == ["--exec", "sh /x/guest.sh"]


@pytest.mark.parametrize("value", ["0", "two", "-1", ""])
def test_bad_vm_cpus_is_refused_naming_the_variable(monkeypatch, value):
    monkeypatch.setenv("HIL_VM_CPUS", value)
    with pytest.raises(vm.VmUnavailable, match="HIL_VM_CPUS"):
        vm.vm_cpus()


def test_guest_script_fails_when_vcan_cannot_be_made(tmp_path):
    rc_file = tmp_path / "rc"
    script = tmp_path / "guest.sh"
    script.write_text(vm._guest_script(["true"], rc_file, {}))
    done = subprocess.run(["sh", str(script)], env=stub_tools(tmp_path, 2), check=False,
                          capture_output=True, text=True)
    assert done.returncode == vm.VCAN_SETUP_FAILED
    assert rc_file.read_text().strip() == str(vm.VCAN_SETUP_FAILED)
    assert "could not create vcan0" in done.stderr


def test_run_in_vm_refuses_when_no_vm_is_possible(monkeypatch):
    monkeypatch.setattr(vm, "vm_problem", lambda: "no qemu here; install it")
    with pytest.raises(vm.VmUnavailable, match="no qemu here"):
        vm.run_in_vm(["true"])


# ---- hil.can.ecu_process -------------------------------------------------------------------------


# What the ECU prints on stderr once its socket is bound (the stand-ins get --iface IFACE first).
BANNER = 'echo "suspension-ecu: $2, triggered mode, T = 1000 us" >&2; '


def stand_in(tmp_path: Path, body: str) -> Path:
    """An executable shell script standing in for the ECU binary (process handling only)."""
    path = tmp_path / "ecu.sh"
    path.write_text("#!/bin/sh\n" + body + "\n")
    path.chmod(0o755)
    return path


def test_missing_binary_says_how_to_build_it(tmp_path):
    with pytest.raises(EcuProcessError, match="make firmware"):
        EcuProcess("vcan0", log_path=tmp_path / "ecu.log", binary=tmp_path / "nope").start()


def test_bad_mode_and_timeout_are_refused(tmp_path):
    with pytest.raises(ValueError, match="mode must be one of"):
        EcuProcess("vcan0", log_path=tmp_path / "l", mode="fast")
    with pytest.raises(ValueError, match="timeout_ms"):
        EcuProcess("vcan0", log_path=tmp_path / "l", timeout_ms=0)


def test_exit_at_start_reports_code_and_output(tmp_path):
    binary = stand_in(tmp_path, 'echo "suspension-ecu: interface $2 missing" >&2; exit 3')
    with pytest.raises(EcuProcessError, match=r"(?s)exit code 3.*interface vcan9 missing"):
        EcuProcess("vcan9", log_path=tmp_path / "ecu.log", binary=binary).start()


def test_clean_and_unclean_stops(tmp_path):
    clean = stand_in(tmp_path, BANNER + "trap 'exit 0' TERM; while :; do sleep 0.01; done")
    ecu = EcuProcess("vcan0", log_path=tmp_path / "ecu.log", binary=clean, timeout_ms=50)
    with ecu:
        assert ecu.running()
        assert ecu.argv[1:] == ["--iface", "vcan0", "--mode", "triggered", "--timeout-ms", "50"]
    assert ecu.returncode == 0
    unclean = stand_in(tmp_path, BANNER + "trap 'exit 4' TERM; while :; do sleep 0.01; done")
    with pytest.raises(EcuProcessError, match="did not exit cleanly"):
        with EcuProcess("vcan0", log_path=tmp_path / "ecu.log", binary=unclean):
            pass


def test_death_during_the_run_is_reported(tmp_path):
    short = stand_in(tmp_path, BANNER + "sleep 0.2; exit 0")
    with pytest.raises(EcuProcessError, match="died while the bench was running"):
        with EcuProcess("vcan0", log_path=tmp_path / "ecu.log", binary=short):
            time.sleep(0.5)


def test_no_banner_means_no_socket_and_is_reported(tmp_path, monkeypatch):
    monkeypatch.setattr(ecu_process, "READY_TIMEOUT_S", 0.3)
    mute = stand_in(tmp_path, "trap 'exit 0' TERM; while :; do sleep 0.01; done")
    ecu = EcuProcess("vcan0", log_path=tmp_path / "ecu.log", binary=mute)
    with pytest.raises(EcuProcessError, match="did not open a CAN socket on vcan0"):
        ecu.start()
    assert not ecu.running()
    # a banner for another interface is not this ECU's
    other = stand_in(tmp_path, 'echo "suspension-ecu: vcan1, triggered mode" >&2; sleep 5')
    with pytest.raises(EcuProcessError, match="no banner 'suspension-ecu: vcan0, "):
        EcuProcess("vcan0", log_path=tmp_path / "ecu.log", binary=other).start()


def test_sources_are_compiled_for_the_guest_whatever_the_environment(tmp_path, monkeypatch):
    import importlib.util
    import sys

    monkeypatch.setattr(sys, "dont_write_bytecode", True)  # as PYTHONDONTWRITEBYTECODE=1
    (tmp_path / "pkg" / "sub").mkdir(parents=True)
    (tmp_path / "pkg" / "sub" / "mod.py").write_text("X = 1\n")
    (tmp_path / "pkg" / "broken.py").write_text("def (:\n")
    vm.compile_sources(tmp_path, ("pkg", "absent"))
    pyc = Path(importlib.util.cache_from_source(str(tmp_path / "pkg" / "sub" / "mod.py")))
    assert pyc.is_file()
    assert not Path(importlib.util.cache_from_source(str(tmp_path / "pkg" / "broken.py"))).exists()
