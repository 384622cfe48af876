"""The fault-injection matrix against the compiled ECU on a real SocketCAN bus.

For each kind of :data:`hil.can.faults.KINDS`, one fresh ECU process (triggered mode, lock-step)
controls the bench's quarter car on a class B road at 30 m/s; the fault starts once the
controller pushes hard (``ONSET_*``), and the run continues until the ECU must be ACTIVE again.
Every frame goes through :class:`hil.can.faults.Injector`; the answers are judged by
:func:`hil.can.faults.judge`. Results: ``summary.json`` and one candump log per kind.

Time: the bench steps in lock-step (the plant advances one period per exchange), so "periods"
are control periods of the car; the ECU's silence watchdog runs on the wall clock, so the silent
kinds also hold the bus quiet for the watchdog timeout plus ``SILENCE_AFTER_S`` of wall time, in
which the ECU ramps on its own timer; the bench applies those ForceCmds as they come.
"""

from __future__ import annotations

import os
import signal
import subprocess
import time
from dataclasses import replace
from pathlib import Path

import can
import numpy as np

from codegen.files import write_json
from codegen.implement.fixedpoint import FixedController, FixedTables
from codegen.inputs.protocol import load_database
from codegen.inputs.vehicle import Vehicle
from hil.can.ecu_process import DEFAULT_BINARY, EcuProcess
from hil.can.faults import KINDS, Delivered, FaultKind, Frame, Injector, Record, judge
from hil.can.interface import BusError
from hil.can.link import LOCKSTEP_ECU_TIMEOUT_MS, FirmwareLink, open_bus
from hil.sim import scenarios
from hil.sim.plant import QuarterCar
from hil.sim.sensors import SensorSet

# The fault starts at the first period after ONSET_MIN where the ECU pushes with at least
# ONSET_FORCE_N (so the ramp has something to ramp), at ONSET_MAX at the latest.
ONSET_MIN, ONSET_FORCE_N, ONSET_MAX = 60, 200.0, 600
TAIL = 30            # periods after the expected return to ACTIVE (three EcuStatus reports)
# The ECU's silence watchdog in the kinds about silence: well above the pauses of a lock-step
# bench in a busy emulated VM (up to 1 s seen on a loaded host). The other kinds keep the
# lock-step default (a pause is no fault).
WATCHDOG_MS = 3000
SILENCE_AFTER_S = 0.2  # wall silence beyond the watchdog: the ramp (20 ms) and its zeros after
UP_LISTEN_S = 0.05  # after `ip link set up`: the ECU's own ForceCmds before the first frame
ANSWER_TIMEOUT_S = 5.0  # a loaded emulated VM answers late, not never
DEAD_WAIT_S = 0.02   # answer wait while no ECU process exists
SCENARIO = "class-e-30"  # a rough road: the design's C1 pushes past ONSET_FORCE_N there


class MatrixError(RuntimeError):
    """The matrix could not run (bus, ECU start, bad kind name); the message says which."""


def select(names: str | None) -> list[FaultKind]:
    """Kinds by comma-separated names (None: all); MatrixError naming an unknown one."""
    if not names:
        return list(KINDS.values())
    chosen = [n.strip() for n in names.split(",") if n.strip()]
    unknown = [n for n in chosen if n not in KINDS]
    if unknown or not chosen:
        raise MatrixError(f"--kinds: unknown {unknown or chosen!r}; kinds: {', '.join(KINDS)}")
    return [KINDS[n] for n in chosen]


class _Bench:
    """The bus side of one run: the link (bench node), a second node, the ECU process."""

    def __init__(self, iface: str, log_path: Path, ecu_log: Path, binary: Path,
                 watchdog_ms: int):
        self.iface, self.binary, self.ecu_log = iface, binary, ecu_log
        self.watchdog_ms = watchdog_ms
        db = load_database()
        self.link = FirmwareLink(open_bus(iface, db), iface, can.Logger(str(log_path)),
                                 db=db)
        # Another node: sends only, receives nothing (a filter no frame matches).
        self.second = can.Bus(interface="socketcan", channel=iface, receive_own_messages=False,
                              can_filters=[{"can_id": 0x7FF, "can_mask": 0x7FF,
                                            "extended": True}])
        self.ecu: EcuProcess | None = None
        self.exits: list[int] = []
        self.starts = 0
        self.down = False

    def start_ecu(self) -> None:
        self.starts += 1
        log = self.ecu_log.with_name(f"{self.ecu_log.stem}-{self.starts}{self.ecu_log.suffix}")
        self.ecu = EcuProcess(self.iface, log_path=log, timeout_ms=self.watchdog_ms,
                              binary=self.binary).start()

    def kill_ecu(self) -> None:
        os.kill(self.ecu.proc.pid, signal.SIGKILL)
        self.ecu.stop(check=False)
        self.ecu = None

    def stop_ecu(self) -> None:
        if self.ecu is not None:
            self.exits.append(self.ecu.stop(check=False))
            self.ecu = None

    def send(self, frame: Frame) -> float:
        """Put ``frame`` on the bus from its node; the wall-clock send time."""
        if frame.node == "bench" and frame.answered:
            return self.link.send_payload(frame.data)
        msg = can.Message(arbitration_id=frame.can_id, data=frame.data,
                          is_extended_id=frame.extended, is_remote_frame=frame.remote,
                          dlc=0 if frame.remote else len(frame.data), timestamp=time.time(),
                          channel=self.iface, is_rx=False)
        try:
            (self.link.bus if frame.node == "bench" else self.second).send(msg)
        except can.CanError as exc:
            raise BusError(f"{self.iface}: sending {frame.can_id:#x} failed: {exc}") from exc
        self.link.log_message(msg)
        return msg.timestamp

    def answers(self, expected: int, timeout_s: float,
                own_echo: int | None = None) -> tuple[list, int, list]:
        """Accepted ForceCmd replies until ``expected`` answers arrived or time is up, the number
        the bench's E2E check refused, and the accepted ForceCmds that echo ``own_echo``: the
        ECU's own periods of a silence these frames end (they echo the frame before it and
        come before the first answer)."""
        base = self.link.counts["received"]
        deadline = time.monotonic() + timeout_s
        replies, own = [], []
        while self.link.counts["received"] - base - len(own) < expected:
            remaining = deadline - time.monotonic()
            if remaining <= 0:
                break
            # Short waits: receive() only returns on an accepted ForceCmd, so after a refused
            # last one it would sit out the whole timeout.
            reply = self.link.receive(min(remaining, 0.05))
            if reply is not None:
                (own if own_echo is not None and reply.echo == own_echo and not replies
                 else replies).append(reply)
        return replies, self.link.counts["received"] - base - len(replies) - len(own), own

    def ip_link(self, state: str) -> None:
        done = subprocess.run(["ip", "link", "set", state, self.iface], capture_output=True,
                              text=True, check=False)
        if done.returncode != 0:
            raise MatrixError(f"`ip link set {state} {self.iface}` failed: {done.stderr.strip()}")
        self.down = state == "down"

    def drain_errors(self) -> None:
        """Take the socket error the kernel left on our sockets when the interface went down."""
        for bus in (self.link.bus, self.second):
            for _ in range(3):
                try:
                    bus.recv(0.0)
                    break
                except can.CanError:
                    continue

    def close(self) -> None:
        try:
            if self.down:  # a run that failed half-way leaves the bus usable for the next
                self.ip_link("up")
            self.stop_ecu()
        finally:
            self.second.shutdown()
            self.link.close()


def _match(sent: list[Delivered], replies: list) -> None:
    """Give each answered frame its ForceCmd: in order, by SensorCounterEcho."""
    pending = [d for d in sent if d.frame.answered]
    at = 0
    for reply in replies:
        for j in range(at, len(pending)):
            if pending[j].frame.data[1] & 0x0F == reply.echo:  # the ECU echoes this nibble
                pending[j].answer = reply.force_raw
                at = j + 1
                break


def _own(period: int, reply, since: float) -> Delivered:
    """A ForceCmd of the ECU's own period in a silence that began with a frame sent at ``since``."""
    return Delivered(period, None, answer=reply.force_raw, at_s=reply.timestamp - since)


def _wait_silently(bench: _Bench, record: Record, period: int, seconds: float,
                   since: float) -> list:
    """Listen without sending for ``seconds``; note when a FAILSAFE EcuStatus arrived (kernel
    receive time) after ``since`` (the answer to the last frame, wall clock), and return the
    ForceCmds of the ECU's own periods that came."""
    end = time.monotonic() + seconds
    replies = []
    while (left := end - time.monotonic()) > 0:
        seen = bench.link.last_status
        try:
            reply = bench.link.receive(min(left, 0.05))
            if reply is not None:
                replies.append(reply)
        except BusError:  # the interface is down: our socket reports it; keep listening
            time.sleep(min(left, 0.005))
        status = bench.link.last_status
        if status is not seen and status is not None and status.mode == "FAILSAFE" \
                and record.silence_detect_s is None:
            record.silence_detect_s = bench.link.last_status_at - since
    record.delivered += [_own(period, r, since) for r in replies]
    return replies


def run_kind(kind: FaultKind, iface: str, vehicle: Vehicle, fixed: dict, out_dir: Path, *,
             seed: int = 0, binary: Path = DEFAULT_BINARY) -> dict:
    """One kind on the bus: returns its judged result (and writes ``<kind>.log``)."""
    most = ONSET_MAX + kind.span + 50 + TAIL
    scenario = scenarios.build(SCENARIO, vehicle)
    sensors = SensorSet.from_vehicle(vehicle)
    road = scenario.road.sample(np.arange(most + 1) * vehicle.dt, seed)
    noise = sensors.noise(most, seed)
    plant = QuarterCar(vehicle)
    record = Record(onset=ONSET_MAX, periods=most)
    bench = _Bench(iface, out_dir / f"{kind.name}.log", out_dir / f"{kind.name}.ecu.log", binary,
                   WATCHDOG_MS if kind.watchdog else LOCKSTEP_ECU_TIMEOUT_MS)
    inj = Injector(kind, bench.link.sender, seed=seed)
    u, restart, last_send = 0.0, False, time.time()
    silent_s = (WATCHDOG_MS / 1000 + SILENCE_AFTER_S) / kind.span if kind.watchdog else 0.0
    # A silence is timed from the ECU's answer to the frame before it (the ECU had that frame
    # then; the bench's own send-to-answer delay is not the ECU's), and its own periods' ForceCmds
    # echo that frame.
    last_answer, silence_from, own_echo = None, None, None
    k = 0
    try:
        bench.start_ecu()
        while inj.onset is None or k < inj.onset + kind.span + 50 + TAIL:
            if inj.onset is None and k >= ONSET_MIN and (abs(u) >= ONSET_FORCE_N
                                                        or k >= ONSET_MAX):
                inj.onset = k
            action = inj.actions(k)
            if action == "kill":
                bench.kill_ecu()
            elif action == "start":
                record.restart_rx = replace(bench.link.force_rx)  # the actuator's check now
                bench.start_ecu()
                restart = True
            elif action == "down":
                bench.ip_link("down")
            elif action == "up":
                bench.ip_link("up")
                bench.drain_errors()
                if not any(d.frame is None for d in record.delivered):
                    record.delivered.append(Delivered(k, None))  # own periods, unseen
                # The ECU's own ForceCmds now reach the bus, their counter far on from the last
                # seen (sends failed while down): the actuator's check re-synchronises on them.
                _wait_silently(bench, record, k, UP_LISTEN_S, silence_from)
            defl_raw, defl = sensors.deflection.read(float(plant.x[0]), float(noise[k, 0]))
            acc_raw, acc = sensors.acceleration.read(plant.body_acc(u), float(noise[k, 1]))
            frames = inj.frames(k, bench.link.encode_sensor(defl, acc), (defl_raw, acc_raw))
            sent, first_send = [], None
            for frame in frames:
                last_send = bench.send(frame)
                first_send = last_send if first_send is None else first_send
                if frame.answered:
                    sent.append(Delivered(k, frame, restart=restart))
                    restart = False
            ends_silence = bool(silent_s and frames and silence_from is not None
                                and record.silence_s is None)
            if ends_silence:
                record.silence_s = first_send - silence_from
            dead = (kind.dead is not None and inj.onset is not None
                    and inj.onset + kind.dead[0] <= k < inj.onset + kind.dead[1]
                    or bench.ecu is not None and not bench.ecu.running())
            replies, refused, early = bench.answers(
                len(sent), DEAD_WAIT_S if dead else ANSWER_TIMEOUT_S,
                own_echo if ends_silence else None)
            record.refused += refused
            _match(sent, replies)
            record.delivered += [_own(k, r, silence_from) for r in early] + sent
            if replies:
                last_answer = replies[-1]
            if silent_s and not frames:
                if silence_from is None:
                    silence_from = last_answer.timestamp
                    own_echo = last_answer.echo
                    record.last_answer_delay_s = last_answer.timestamp - last_send
                own = _wait_silently(bench, record, k, silent_s, silence_from)
                replies = replies + own
            if replies:
                u = replies[-1].force_N  # the actuator applies the newest accepted command
            status = bench.link.last_status
            if status is not None and (not record.statuses or record.statuses[-1][2] is not status):
                record.statuses.append((k, status.as_dict(), status))
            record.applied.append(u)
            plant.advance(u, road[k:k + 2])
            k += 1
        bench.link.receive(0.2)  # the EcuStatus after the last answer
        status = bench.link.last_status
        if status is not None and record.statuses[-1][2] is not status:
            record.statuses.append((k, status.as_dict(), status))
    finally:
        bench.close()
    record.onset, record.periods = inj.onset, k
    record.statuses = [(p, s) for p, s, _ in record.statuses]
    record.ecu_exit = bench.exits
    record.bench_e2e_errors = bench.link.counts["e2e_errors"]
    tables = FixedTables.from_json(fixed)
    return judge(kind, record, FixedController(tables), force_limit_raw=tables.force_limit_raw,
                 force_scale=tables.force_scale, period_s=vehicle.dt,
                 watchdog_s=WATCHDOG_MS / 1000)


def run_matrix(kinds: list[FaultKind], iface: str, vehicle: Vehicle, fixed: dict,
               out_dir: Path, *, seed: int = 0, binary: Path = DEFAULT_BINARY,
               progress=None) -> dict:
    """Every kind in turn (one ECU process each); writes and returns ``summary.json``."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    (out_dir / "summary.json").unlink(missing_ok=True)
    results, t0 = [], time.monotonic()
    for kind in kinds:
        started = time.monotonic()
        result = run_kind(kind, iface, vehicle, fixed, out_dir, seed=seed, binary=binary)
        result["wall_s"] = round(time.monotonic() - started, 1)
        results.append(result)
        if progress is not None:
            progress(result)
    judged = [r for r in results if not r["informational"]]
    summary = {
        "scenario": SCENARIO, "seed": seed, "iface": iface, "ecu_mode": "triggered",
        "watchdog_ms": {"silence_kinds": WATCHDOG_MS, "others": LOCKSTEP_ECU_TIMEOUT_MS},
        "period_s": vehicle.dt,
        "onset": {"min_period": ONSET_MIN, "force_N": ONSET_FORCE_N, "max_period": ONSET_MAX},
        "vehicle": {"file": str(vehicle.path), "sha256": vehicle.sha256},
        "kinds_tried": len(judged), "kinds_passed": sum(r["passed"] for r in judged),
        "informational": [r["kind"] for r in results if r["informational"]],
        "wall_s": round(time.monotonic() - t0, 1),
        "results": results,
    }
    write_json(out_dir / "summary.json", summary)
    return summary


def format_kinds(kinds: list[FaultKind]) -> str:
    """What each kind injects and the reaction the firmware's rules expect (Markdown)."""
    lines = ["| kind | injected | expected reaction |", "| --- | --- | --- |"]
    lines += [f"| {k.name} | {k.injected} | {k.expected} |" for k in kinds]
    return "\n".join(lines)


def format_table(summary: dict) -> str:
    """The matrix as a Markdown table (docs/bench.md)."""
    head = ("| kind | fail-safe after (periods) | max abs F (N) | ramp (max step N / periods) "
            "| recovery (periods) | lost / not sent | rejected | verdict |")
    lines = [head, "| " + " | ".join(["---"] * 8) + " |"]
    for r in summary["results"]:
        m = r["measured"]
        fs = ("-" if not m["failsafe"] else
              f"{m['silence_to_failsafe_ms']} ms (watchdog)" if m["silence_to_failsafe_ms"]
              is not None else "watchdog" if m["time_to_failsafe_periods"] is None
              else str(m["time_to_failsafe_periods"]))
        ramp = ("-" if m["ramp_periods"] is None else "unseen (bus down)"
                if m["ramp_max_step_N"] is None else f"{m['ramp_max_step_N']} / {m['ramp_periods']}"
                + (f" (0 at {m['silence_to_zero_ms']} ms)" if m["silence_to_zero_ms"] else ""))
        rec = "-" if m["recovery_periods"] is None else str(m["recovery_periods"])
        failed = ", ".join(k for k, ok in r["checks"].items() if not ok)
        verdict = (f"info ({failed or 'all checks held'})" if r["informational"]
                   else "pass" if r["passed"] else f"FAIL: {failed}")
        lines.append(f"| {r['kind']} | {fs} | {m['max_abs_force_N']} | {ramp} | {rec} | "
                     f"{m['frames_lost']} / {m['frames_not_delivered']} | "
                     f"{m['rejected_frames'] if m['rejected_frames'] is not None else '-'} | "
                     f"{verdict} |")
    return "\n".join(lines)
