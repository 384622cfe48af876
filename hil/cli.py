"""``python -m hil``: bench runs (``run``), the demo comparison (``demo``), scenario ``list``.

Exit codes: 0 done, 1 a run failed (bus, firmware, a diverging loop), 2 bad options or input files
(the message names the option, field or file line), 3 the demo's runs completed but the firmware
missed the 1 % agreement with the float design.

Results: the firmware run of a scenario in ``build/hil/<scenario>/``, every other controller in
``build/hil/<scenario>/<controller>/`` (or ``--out DIR``), so runs never overwrite each other.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
from collections.abc import Sequence
from contextlib import ExitStack
from pathlib import Path

from codegen.inputs.vehicle import DEFAULT_VEHICLE, VehicleFileError, load_vehicle
from hil import vm
from hil.can import interface
from hil.can import link as can_link
from hil.sim import scenarios
from hil.sim.controllers import ALL_CONTROLLERS, DEFAULT_DESIGN, DesignError, load_design
from hil.sim.road import RoadError
from hil.sim.run import (
    RunError,
    add_plots,
    add_reference,
    progress_bar,
    run_scenario,
    sample_count,
    summary_line,
)
from hil.sim.scenarios import Scenario
from hil.sim.sensors import SensorError, SensorSet

BUILD = Path(__file__).resolve().parent.parent / "build"
DEMO_SCENARIOS = ("class-b-30", "bump")
DEMO_CONTROLLERS = ("firmware", "c2", "passive")
# Issue #4: firmware over CAN within 1 % of the float design (RMS body acceleration) on these.
REL_ERR_LIMIT = 0.01
C1_IMPLEMENTATIONS = ("firmware", "fixed")  # what 'vs float' is an error of
CHECK_FAILED = 3  # exit code of a demo whose runs completed but missed REL_ERR_LIMIT
PROGRESS_MIN_STEPS = 5000


class UsageError(ValueError):
    """Bad options or input: reported with the option/field named, exit 2."""


def _finite(kind: str):
    def parse(text: str) -> float:
        try:
            value = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"not a number: {text!r}") from None
        if not math.isfinite(value) or (kind == "positive" and value <= 0):
            raise argparse.ArgumentTypeError(f"must be a {kind} number, got {text!r}")
        return value
    return parse


def _seed(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not an integer: {text!r}") from None
    if value < 0:
        raise argparse.ArgumentTypeError(f"must be >= 0, got {text!r}")
    return value


def _substeps(text: str) -> int:
    value = _seed(text)
    if value < 1:
        raise argparse.ArgumentTypeError(f"must be >= 1, got {text!r}")
    return value


def _common(p: argparse.ArgumentParser) -> None:
    p.add_argument("--vehicle", type=Path, default=DEFAULT_VEHICLE, metavar="FILE",
                   help="vehicle file (default: %(default)s)")
    p.add_argument("--design", type=Path, default=DEFAULT_DESIGN, metavar="FILE",
                   help="design.json from `make design-json` (default: %(default)s)")
    p.add_argument("--duration", type=_finite("positive"), metavar="S",
                   help="simulated seconds (default: the scenario's)")
    p.add_argument("--seed", type=_seed, default=0, metavar="N",
                   help="seeds the road and the sensor noise (default: 0)")
    p.add_argument("--bus", default="auto", metavar="auto|vcan0|vm|IFACE",
                   help="CAN bus for the firmware: an interface here, a VM, or auto (default)")
    p.add_argument("--realtime", action="store_true",
                   help="pace the firmware run at the sample period instead of lock-step")
    p.add_argument("--firmware-binary", type=Path, metavar="FILE",
                   help="ECU executable (default: hil.can.link's, build/firmware/suspension-ecu)")
    p.add_argument("--no-plots", action="store_true", help="skip the PNG plots")
    p.add_argument("--no-reference", action="store_true",
                   help="skip the float design beside each run (after a run in the VM the host "
                        "adds it)")


def parser() -> argparse.ArgumentParser:
    top = argparse.ArgumentParser(prog="python -m hil", description=__doc__.split("\n")[0])
    sub = top.add_subparsers(dest="command", required=True, metavar="{run,demo,list}")

    run = sub.add_parser("run", help="one scenario with one controller")
    run.add_argument("--scenario", required=True, metavar="NAME",
                     help=f"one of: {', '.join(scenarios.names())}")
    run.add_argument("--controller", choices=ALL_CONTROLLERS, default="firmware",
                     help="firmware over CAN (default) or an in-process controller")
    _common(run)
    run.add_argument("--out", type=Path, metavar="DIR",
                     help="results directory (default: build/hil/<scenario>[/<controller>])")
    run.add_argument("--road-csv", metavar="FILE", help="distance_m,height_m profile (csv)")
    run.add_argument("--speed", type=_finite("positive"), metavar="M_S",
                     help="speed over the --road-csv profile (m/s)")
    run.add_argument("--defl-bias", type=_finite("finite"), default=0.0, metavar="M",
                     help="bias of the deflection sensor (m)")
    run.add_argument("--acc-bias", type=_finite("finite"), default=0.0, metavar="M_S2",
                     help="bias of the accelerometer (m/s²)")
    run.add_argument("--substeps", type=_substeps, default=1, metavar="N",
                     help="plant steps per sample period (road sampled that finely)")

    demo = sub.add_parser("demo", help="class-b-30 and bump with firmware, c2 and passive")
    _common(demo)
    demo.add_argument("--controllers", default=",".join(DEMO_CONTROLLERS), metavar="LIST",
                      help="comma-separated (default: %(default)s)")

    sub.add_parser("list", help="print the scenario names")
    return top


def default_out(scenario: str, controller: str) -> Path:
    base = BUILD / "hil" / scenario
    return base if controller == "firmware" else base / controller


def _resolve_bus(args, needs_bus: bool, argv: Sequence[str]) -> tuple[str | None, int | None]:
    """(iface, None) to run here, or (None, exit code) when the command was re-run in the VM.

    The guest skips the plots (matplotlib is slow under emulation); the caller draws them here.
    """
    if not needs_bus:
        if args.realtime:
            raise UsageError("--realtime: only with the firmware controller (the bus link paces)")
        return None, None
    iface = interface.resolve_bus(args.bus)
    if iface == "vm":
        # Only the firmware runs need the bus: the in-process controllers, the float reference
        # and the plots are done here, where Python is fast.
        guest_argv = vm.with_option(argv, "--controllers", "firmware") \
            if args.command == "demo" else list(argv)
        guest_argv += [flag for flag in ("--no-plots", "--no-reference")
                       if not getattr(args, flag[2:].replace("-", "_"))]
        sys.stdout.flush()  # ours before the guest's
        return None, vm.reexec_in_vm(guest_argv)  # it sets --bus vcan0 for the guest
    return iface, None


def _run_jobs(args, argv: Sequence[str], vehicle, design, jobs: list[tuple[Scenario, str, Path]],
              sensors: SensorSet) -> tuple[list[dict], int | None]:
    """Run (scenario, controller, out_dir) jobs here, or all of them in one VM.

    Returns (metrics of each job, None), or ([], exit code of the VM run) after drawing that run's
    plots on the host.
    """
    for sc, _, _ in jobs:  # before a VM boots or an ECU starts
        sample_count(args.duration or sc.duration, vehicle.dt)
    iface, code = _resolve_bus(args, any(c == "firmware" for _, c, _ in jobs), argv)
    if code is None:
        return [_one_run(args, vehicle, design, sc, c, iface, out, sensors)
                for sc, c, out in jobs], None
    if code not in (0, CHECK_FAILED):
        return [], code
    # The VM ran the firmware jobs alone; the rest of every job is done here.
    results = []
    for sc, c, out in jobs:
        if c != "firmware":
            results.append(_one_run(args, vehicle, design, sc, c, None, out, sensors))
            continue
        if not args.no_reference:
            add_reference(out, sc, vehicle, design.link("float"), sensors)
        results.append(add_plots(out, vehicle) if not args.no_plots else
                       json.loads((out / "metrics.json").read_text(encoding="utf-8")))
    return results, None


def _print_plots(results: list[dict]) -> None:
    paths = [p for r in results for p in r.get("plots", [])]
    if paths:
        print("\nplots:\n" + "\n".join(f"  {p}" for p in paths))


def _one_run(args, vehicle, design, scenario, controller: str, iface: str | None,
             out_dir: Path, sensors: SensorSet) -> dict:
    """Run one controller on one scenario, the float design alongside."""
    reference = None if controller == "float" or args.no_reference else design.link("float")
    n_steps = (args.duration or scenario.duration) / vehicle.dt
    # In the VM stderr is the console, not a terminal: the host says whether it has one.
    on_terminal = sys.stderr.isatty() or os.environ.get(vm.TERMINAL_ENV) == "1"
    show = on_terminal and (n_steps >= PROGRESS_MIN_STEPS or args.realtime)
    progress = progress_bar(f"{scenario.name}/{controller}") if show else None
    with ExitStack() as stack:
        if controller == "firmware":
            kwargs = {"binary": args.firmware_binary} if args.firmware_binary else {}
            link = stack.enter_context(can_link.firmware_link(
                iface, log_path=out_dir / "bus.log", realtime=args.realtime,
                period_s=vehicle.dt, **kwargs))
        else:
            link = design.link(controller)
            stack.callback(link.close)
        result = run_scenario(scenario, link, vehicle, out_dir=out_dir, duration=args.duration,
                              seed=args.seed, reference=reference, sensors=sensors,
                              substeps=getattr(args, "substeps", 1), plots=not args.no_plots,
                              progress=progress)
    print(summary_line(result), flush=True)
    return result


def _load(args):
    vehicle = load_vehicle(args.vehicle)
    return vehicle, load_design(vehicle, args.design)


def cmd_run(args, argv: Sequence[str]) -> int:
    vehicle, design = _load(args)
    scenario = scenarios.build(args.scenario, vehicle, road_csv=args.road_csv, speed=args.speed)
    sensors = SensorSet.from_vehicle(vehicle, args.defl_bias, args.acc_bias)
    out_dir = args.out or default_out(scenario.name, args.controller)
    results, code = _run_jobs(args, argv, vehicle, design, [(scenario, args.controller, out_dir)],
                              sensors)
    if code is not None:
        return code
    print(format_table(results))
    print(f"results: {out_dir}/metrics.json")
    _print_plots(results)
    return 0


def cmd_demo(args, argv: Sequence[str]) -> int:
    controllers = [c.strip() for c in args.controllers.split(",") if c.strip()]
    bad = [c for c in controllers if c not in ALL_CONTROLLERS]
    if bad or not controllers:
        raise UsageError(f"--controllers: unknown {bad or controllers!r}; choose from "
                         f"{', '.join(ALL_CONTROLLERS)}")
    vehicle, design = _load(args)
    jobs = [(sc, c, default_out(sc.name, c))
            for sc in (scenarios.build(name, vehicle) for name in DEMO_SCENARIOS)
            for c in controllers]
    results, code = _run_jobs(args, argv, vehicle, design, jobs, SensorSet.from_vehicle(vehicle))
    if code is not None:
        return code
    print(format_table(results))
    print(f"results: {BUILD / 'hil'}/<scenario>/[<controller>/]metrics.json")
    _print_plots(results)
    failed = [r for r in results if r["controller"] == "firmware" and r["reference"]
              and not r["reference"]["rel_err"] <= REL_ERR_LIMIT]
    for r in failed:
        print(f"FAIL: {r['scenario']}: firmware differs from the float design by "
              f"{100 * r['reference']['rel_err']:.3f} % (limit {100 * REL_ERR_LIMIT:g} %)",
              file=sys.stderr)
    return CHECK_FAILED if failed else 0


def format_table(results: list[dict]) -> str:
    """Comparison table: RMS and peaks, constraint verdicts, change against passive and float."""
    head = (f"{'scenario':<12} {'controller':<10} {'rms acc':>8} {'rms defl':>9} {'rms load':>9} "
            f"{'rms F':>7} {'pk acc':>7} {'pk defl':>8} {'pk load':>8} {'pk F':>7} "
            f"{'stroke':>6} {'load':>5} {'force':>5} {'vs pass.':>8} {'vs float':>9}")
    units = (f"{'':<12} {'':<10} {'m/s²':>8} {'mm':>9} {'N':>9} {'N':>7} {'m/s²':>7} "
             f"{'mm':>8} {'N':>8} {'N':>7} {'':>6} {'':>5} {'':>5} {'acc':>8} {'acc':>9}")
    lines = [head, units]
    passive = {r["scenario"]: r["rms"]["body_acc"] for r in results if r["controller"] == "passive"}
    for r in results:
        rms, pk, ok = r["rms"], r["peak"], r["constraints"]
        base = passive.get(r["scenario"])
        vs_passive = (f"{100 * (rms['body_acc'] / base - 1):+7.1f}%"
                      if base and r["controller"] != "passive" else f"{'-':>8}")
        ref = r.get("reference")
        vs_float = (f"{100 * ref['rel_err']:8.4f}%" if ref and ref["rel_err"] is not None
                    and r["controller"] in C1_IMPLEMENTATIONS else f"{'-':>9}")
        lines.append(
            f"{r['scenario']:<12} {r['controller']:<10} {rms['body_acc']:8.3f} "
            f"{1e3 * rms['susp_defl']:9.2f} {rms['tire_load']:9.1f} {rms['force']:7.1f} "
            f"{pk['body_acc']:7.2f} {1e3 * pk['susp_defl']:8.2f} {pk['tire_load']:8.1f} "
            f"{pk['force']:7.1f} {_verdict(ok['stroke_ok']):>6} {_verdict(ok['tire_load_ok']):>5} "
            f"{_verdict(ok['force_ok']):>5} {vs_passive} {vs_float}")
    lines.append("constraints judged on 3·RMS for random roads, peaks for bumps; "
                 "'vs float' = |ΔRMS body acc.| of the C1 implementations against the float\n"
                 "design on the same road and noise (metrics.json has it for every run)")
    return "\n".join(lines)


def _verdict(ok: bool) -> str:
    return "ok" if ok else "FAIL"


def main(argv: Sequence[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    p = parser()
    args = p.parse_args(argv)  # exits 2 with the option named on bad syntax
    if args.command == "list":
        print("\n".join(scenarios.names()))
        return 0
    sub = {"run": cmd_run, "demo": cmd_demo}[args.command]
    try:
        return sub(args, argv)
    except (UsageError, VehicleFileError, RoadError, DesignError, SensorError, RunError) as exc:
        print(f"python -m hil {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except (RuntimeError, OSError, ArithmeticError) as exc:
        print(f"python -m hil {args.command}: failed: {exc}", file=sys.stderr)
        return 1
