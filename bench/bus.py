"""Speed of the bench's bus link to the firmware, for ``make bench-hil``.

``python -m bench.bus --iface vcan0 --out build/bench/hil.json`` runs the real ECU in one process
on one bus (so in one VM where there is no host CAN). One lock-step session alternates, in
``--rounds`` rounds, three ways of stepping it (``--steps`` steps each in all), so a change in the
machine's load falls on all three alike:

- raw echo: prebuilt, E2E-protected sensor frames sent with python-can, each followed by waiting
  for its ForceCmd, nothing coded or checked in Python: the floor of any lock-step;
- lock-step: sensor frames through the link's per-frame path (encode, E2E, send, receive, decode,
  check) as fast as each answer comes back;
- full scenario: ``class-b-30`` through :func:`hil.sim.run.run_scenario` as ``python -m hil run``
  does it where the bus is (road, sensors, plant, trace; the float reference and the plots are the
  host's work).

A second session:

- real time: ``--rt-steps`` frames paced at the vehicle's sample period, with the link's
  sensor-to-force latency (send instant to the kernel receive timestamp of the answer), its
  jitter, the send-instant delay and the late-frame count
  (:meth:`hil.can.link.FirmwareLink.timing`).

``ratios`` relates the three rates, which depend on the machine far less than the rates do:
full scenario / lock-step (the bench's own cost per step; target >= 0.9) and lock-step / raw echo
(the link's).

The sensor values are a fixed sweep inside the DBC ranges, so runs compare. Where it ran (host or
VM, TCG or KVM, kernel) is recorded with the figures: they mean nothing without it.
"""

from __future__ import annotations

import argparse
import math
import os
import platform
import sys
import time
from pathlib import Path

import can

from codegen.files import write_json
from codegen.inputs.protocol import ProtocolError
from codegen.inputs.vehicle import DEFAULT_VEHICLE, load_vehicle
from hil.can.ecu_process import DEFAULT_BINARY
from hil.can.link import firmware_link
from hil.sim import scenarios
from hil.sim.run import run_scenario

FULL_SCENARIO = "class-b-30"


def sensor_sweep(k: int) -> tuple[float, float]:
    """Deterministic readings for step ``k``: 2 Hz / 7 Hz sines at half the DBC full scale,
    rounded to the DBC resolution (1e-5 m, 0.002 m/s²)."""
    defl = round(0.05 * math.sin(2 * math.pi * 2.0 * k * 1e-3) / 1e-5) * 1e-5
    acc = round(20.0 * math.sin(2 * math.pi * 7.0 * k * 1e-3) / 0.002) * 0.002
    return defl, acc


def where() -> str:
    """Where the figures were measured."""
    if os.environ.get("HIL_IN_VM") == "1":
        accel = "KVM" if os.environ.get("HIL_VM_KVM") == "1" else "TCG (no KVM)"
        return f"virtme-ng VM, QEMU {accel}, kernel {platform.release()}"
    return f"host, kernel {platform.release()}"


def realtime(iface: str, steps: int, period_s: float, log_dir: Path, binary: Path) -> dict:
    """One real-time ECU session of ``steps`` steps; frame accounting, rate and timing."""
    with firmware_link(iface, log_path=log_dir / "realtime.log", realtime=True,
                       period_s=period_s, binary=binary) as link:
        started = time.perf_counter()
        for k in range(steps):
            link.step(*sensor_sweep(k))
        elapsed = time.perf_counter() - started
        frames, timing = link.frames(), link.timing()
    if frames["lost"] or frames["e2e_errors"]:
        raise RuntimeError(f"bus bench: frames lost or failing E2E: {frames}")
    return {"steps": steps, "seconds": elapsed, "steps_per_s": steps / elapsed,
            "frames": frames, "timing": timing}


def _raw_round(link, first: int, count: int) -> float:
    """Seconds for ``count`` prebuilt, E2E-protected sensor frames sent with bare python-can,
    each followed by waiting for its ForceCmd: nothing coded or checked in Python."""
    sensor_id, force_id = link.sensor_msg.frame_id, link.force_msg.frame_id
    frames = [can.Message(arbitration_id=sensor_id, is_extended_id=False,
                          data=link.sender.protect(link.encode_sensor(*sensor_sweep(k))))
              for k in range(first, first + count)]
    bus, timeout = link.bus, link.timeout_s
    started = time.perf_counter()
    for k, frame in enumerate(frames, first):
        bus.send(frame)
        while (reply := bus.recv(timeout)) is not None and reply.arbitration_id != force_id:
            pass
        if reply is None:
            raise RuntimeError(f"raw echo: no ForceCmd for sensor frame {k} in {timeout} s")
    elapsed = time.perf_counter() - started
    # The link did not see those answers: its receivers start again from the next ones.
    link.force_rx.reset()
    link.status_rx.reset()
    return elapsed


def _lockstep_round(link, first: int, count: int) -> float:
    """Seconds for ``count`` lock-step steps through the link's per-frame path."""
    started = time.perf_counter()
    for k in range(first, first + count):
        link.step(*sensor_sweep(k))
    return time.perf_counter() - started


def interleaved(iface: str, steps: int, rounds: int, vehicle_path: Path, log_dir: Path,
                binary: Path) -> dict:
    """Raw echo, lock-step and full-scenario rates in one ECU session, in alternating rounds.

    Each round runs steps/rounds steps of each kind, so a change in the machine's load during
    the run (other jobs, other VMs) falls on all three alike. The full scenario's time is its
    closed loop and the set-up before it (``wall`` of :func:`hil.sim.run.run_scenario`; the
    metrics and files after the loop are not counted).
    """
    vehicle = load_vehicle(vehicle_path)
    scenario = scenarios.build(FULL_SCENARIO, vehicle)
    count = steps // rounds
    seconds = dict.fromkeys(("raw_echo", "lockstep", "full_scenario"), 0.0)
    with firmware_link(iface, log_path=log_dir / "lockstep.log", period_s=vehicle.dt,
                       binary=binary) as link:
        for r in range(rounds):
            seconds["raw_echo"] += _raw_round(link, 2 * r * count, count)
            seconds["lockstep"] += _lockstep_round(link, (2 * r + 1) * count, count)
            result = run_scenario(scenario, link, vehicle, out_dir=log_dir / "full-scenario",
                                  duration=count * vehicle.dt, seed=r, plots=False)
            seconds["full_scenario"] += result["wall"]["setup_s"] + result["wall"]["loop_s"]
        frames = link.frames()
    if frames["lost"] or frames["e2e_errors"] or frames["stale"]:
        raise RuntimeError(f"bus bench: frames lost, stale or failing E2E: {frames}")
    n = count * rounds
    return {
        "rounds": rounds, "frames": frames,
        "raw_echo": {"steps": n, "seconds": seconds["raw_echo"],
                     "round_trips_per_s": n / seconds["raw_echo"]},
        "lockstep": {"steps": n, "seconds": seconds["lockstep"],
                     "steps_per_s": n / seconds["lockstep"]},
        "full_scenario": {"scenario": FULL_SCENARIO, "steps": n,
                          "seconds": seconds["full_scenario"],
                          "steps_per_s": n / seconds["full_scenario"]},
    }


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m bench.bus", description=__doc__.split("\n")[0])
    p.add_argument("--iface", default=os.environ.get("HIL_BUS_IFACE", "vcan0"))
    p.add_argument("--out", type=Path, required=True, help="JSON file to write")
    p.add_argument("--steps", type=int, default=5000,
                   help="steps of the raw echo, the lock-step and the full scenario (default 5000)")
    p.add_argument("--rounds", type=int, default=5,
                   help="alternating rounds the --steps are split into (default 5)")
    p.add_argument("--rt-steps", type=int, default=3000, help="real-time steps (default 3000)")
    p.add_argument("--rt-period-ms", type=float, metavar="MS",
                   help="real-time period (default: the vehicle's sample period)")
    p.add_argument("--vehicle", type=Path, default=DEFAULT_VEHICLE)
    p.add_argument("--binary", type=Path, default=DEFAULT_BINARY)
    args = p.parse_args(argv)
    for option, value in (("--steps", args.steps), ("--rt-steps", args.rt_steps)):
        if value < 100:
            p.error(f"{option}: must be >= 100, got {value}")
    if not 1 <= args.rounds <= args.steps // 100:
        p.error(f"--rounds: must be 1..{args.steps // 100} (at least 100 steps a round), got "
                f"{args.rounds}")
    period_s = load_vehicle(args.vehicle).dt
    rt_period_s = period_s if args.rt_period_ms is None else args.rt_period_ms / 1000
    if not (math.isfinite(rt_period_s) and rt_period_s > 0):
        p.error(f"--rt-period-ms: must be > 0, got {args.rt_period_ms}")
    log_dir = args.out.parent / "hil-bus-logs"
    try:
        result = {
            "part": "hil", "where": where(), "iface": args.iface, "period_s": period_s,
            **interleaved(args.iface, args.steps, args.rounds, args.vehicle, log_dir,
                          args.binary),
            "realtime": realtime(args.iface, args.rt_steps, rt_period_s, log_dir, args.binary),
        }
    except (RuntimeError, OSError, ValueError, ProtocolError) as exc:
        print(f"python -m bench.bus: {exc}", file=sys.stderr)
        return 1
    raw, lock, full = (result[k] for k in ("raw_echo", "lockstep", "full_scenario"))
    result["ratios"] = {
        "full_scenario_over_lockstep": full["steps_per_s"] / lock["steps_per_s"],
        "lockstep_over_raw_echo": lock["steps_per_s"] / raw["round_trips_per_s"],
        "full_scenario_over_raw_echo": full["steps_per_s"] / raw["round_trips_per_s"],
    }
    write_json(args.out, result, indent=2)
    rt, ratios = result["realtime"]["timing"], result["ratios"]
    print(f"bus bench ({result['where']}): raw echo {raw['round_trips_per_s']:.0f} round trips/s,"
          f" lock-step {lock['steps_per_s']:.0f} steps/s, full scenario {full['steps_per_s']:.0f}"
          f" steps/s (x{ratios['full_scenario_over_lockstep']:.2f} of lock-step, lock-step "
          f"x{ratios['lockstep_over_raw_echo']:.2f} of raw echo); real time "
          f"latency mean {1e6 * rt['latency_mean_s']:.0f} us, p99 {1e6 * rt['latency_p99_s']:.0f}"
          f" us, jitter (std) {1e6 * rt['latency_jitter_std_s']:.0f} us, late "
          f"{rt['late_frames']}/{rt['steps']} at T = {1e3 * rt['period_s']:g} ms, bench overruns "
          f"{rt['bench_overruns']}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
