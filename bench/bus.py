"""Speed of the bench's bus link to the firmware, for ``make bench-hil``.

``python -m bench.bus --iface vcan0 --out build/bench/hil.json`` runs the real ECU in one process
on one bus (so in one VM where there is no host CAN). One lock-step session interleaves three ways
of stepping it, ``--steps`` steps each, at every 1 % of the full scenario's steps
(:func:`interleaved`), so a change in the machine's load falls on all three alike:

- raw echo: prebuilt, E2E-protected sensor frames sent with python-can, each followed by waiting
  for its ForceCmd, nothing coded or checked in Python: the floor of any lock-step;
- lock-step: sensor frames through the link's per-frame path (encode, E2E, send, receive, decode,
  check) as fast as each answer comes back;
- full scenario: one ``class-b-30`` run through :func:`hil.sim.run.run_scenario` as
  ``python -m hil run`` does it where the bus is (set-up, road, sensors, plant, trace; the float
  reference and the plots are the host's work).

A second session:

- real time: ``--rt-steps`` frames paced at the vehicle's sample period, with the link's
  sensor-to-force latency (send instant to the kernel receive timestamp of the answer), its
  jitter, the send-instant delay and the late-frame count
  (:meth:`hil.can.link.FirmwareLink.timing`).

A short warm-up of each kind runs first, untimed (its seconds are reported): the first run of any
code in a TCG guest pays for its translation once.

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
WARMUP_STEPS = 200  # steps of each kind run once before the timed ones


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


def interleaved(iface: str, steps: int, vehicle_path: Path, log_dir: Path,
                binary: Path) -> dict:
    """Raw echo, lock-step and full-scenario rates in one ECU session, interleaved finely.

    One ``class-b-30`` run of ``steps`` steps (:func:`hil.sim.run.run_scenario`, its set-up once,
    as ``python -m hil run`` does it) reports its progress every 1 % of its steps; at each report
    as many raw-echo and lock-step steps run as the scenario has done since the last one. A change
    in the machine's load (on this machine the same 1 000 steps took from 2.0 to 3.4 s within a
    minute) so falls on all three alike. The full scenario's time is its set-up and closed loop
    (``wall``; the metrics and files after the loop are not counted) less the time spent in those
    reports. Only its time is a result: the ECU it steps also answers the other kinds' frames in
    between, so its controller state, and the run's metrics, are not those of a real run. A
    warm-up of :data:`WARMUP_STEPS` steps of each kind runs first, reported as ``warmup`` but not
    counted.
    """
    vehicle = load_vehicle(vehicle_path)
    scenario = scenarios.build(FULL_SCENARIO, vehicle)
    warm = min(steps, WARMUP_STEPS)
    seconds = {"raw_echo": 0.0, "lockstep": 0.0, "inside": 0.0}
    taken = 0  # raw-echo (and lock-step) steps run so far

    def full_run(count: int, seed: int, progress=None) -> dict:
        return run_scenario(scenario, link, vehicle, out_dir=log_dir / "full-scenario",
                            duration=count * vehicle.dt, seed=seed, plots=False,
                            progress=progress)["wall"]

    def beside(done: int, _total: int) -> None:
        nonlocal taken
        started = time.monotonic()
        first, count = 2 * taken, done - taken
        seconds["raw_echo"] += _raw_round(link, first, count)
        seconds["lockstep"] += _lockstep_round(link, first + count, count)
        taken = done
        seconds["inside"] += time.monotonic() - started

    with firmware_link(iface, log_path=log_dir / "lockstep.log", period_s=vehicle.dt,
                       binary=binary) as link:
        # Not counted: under TCG the first run of any code is translated first, a one-off cost
        # that would fall on whichever kind runs a code path first (the full scenario's set-up
        # reaches most new code: 0.67 s on its first call in the VM, 0.04 s after).
        first = 2 * steps
        wall = full_run(warm, 1)
        warmup = {"steps": warm, "raw_echo_s": _raw_round(link, first, warm),
                  "lockstep_s": _lockstep_round(link, first + warm, warm),
                  "full_scenario_s": wall["setup_s"] + wall["loop_s"]}
        wall = full_run(steps, 0, beside)
        frames = link.frames()
    if frames["lost"] or frames["e2e_errors"] or frames["stale"]:
        raise RuntimeError(f"bus bench: frames lost, stale or failing E2E: {frames}")
    if taken != steps:
        raise RuntimeError(f"bus bench: {taken} raw-echo steps beside {steps} scenario steps")
    full_s = wall["setup_s"] + wall["loop_s"] - seconds["inside"]
    return {
        "frames": frames, "warmup": warmup,
        "raw_echo": {"steps": steps, "seconds": seconds["raw_echo"],
                     "round_trips_per_s": steps / seconds["raw_echo"]},
        "lockstep": {"steps": steps, "seconds": seconds["lockstep"],
                     "steps_per_s": steps / seconds["lockstep"]},
        "full_scenario": {"scenario": FULL_SCENARIO, "steps": steps, "seconds": full_s,
                          "setup_s": wall["setup_s"], "steps_per_s": steps / full_s},
    }


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m bench.bus", description=__doc__.split("\n")[0])
    p.add_argument("--iface", default=os.environ.get("HIL_BUS_IFACE", "vcan0"))
    p.add_argument("--out", type=Path, required=True, help="JSON file to write")
    p.add_argument("--steps", type=int, default=5000,
                   help="steps of the raw echo, the lock-step and the full scenario (default 5000)")
    p.add_argument("--rt-steps", type=int, default=3000, help="real-time steps (default 3000)")
    p.add_argument("--rt-period-ms", type=float, metavar="MS",
                   help="real-time period (default: the vehicle's sample period)")
    p.add_argument("--vehicle", type=Path, default=DEFAULT_VEHICLE)
    p.add_argument("--binary", type=Path, default=DEFAULT_BINARY)
    args = p.parse_args(argv)
    for option, value in (("--steps", args.steps), ("--rt-steps", args.rt_steps)):
        if value < 100:
            p.error(f"{option}: must be >= 100, got {value}")
    period_s = load_vehicle(args.vehicle).dt
    rt_period_s = period_s if args.rt_period_ms is None else args.rt_period_ms / 1000
    if not (math.isfinite(rt_period_s) and rt_period_s > 0):
        p.error(f"--rt-period-ms: must be > 0, got {args.rt_period_ms}")
    log_dir = args.out.parent / "hil-bus-logs"
    try:
        result = {
            "part": "hil", "where": where(), "iface": args.iface, "period_s": period_s,
            **interleaved(args.iface, args.steps, args.vehicle, log_dir,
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
