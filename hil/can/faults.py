"""Fault injection on the sensor-frame stream, and the judgement of the ECU's reaction.

The bench makes one genuine SensorFrame per control period; an :class:`Injector` turns it into
the frames that actually reach the bus in that period (none, late ones, copies, corrupted ones,
another node's frames, ...) and the actions around them (interface down/up, ECU killed and
restarted, bus silence). Everything here is free of the bus, so the injection plans and the
judgement are tested on the host; :mod:`hil.can.fault_matrix` runs them against the firmware.

Judgement (:func:`judge`) replays the ECU's decisions with an independent model: the C1 tables
through the bit-exact fixed-point controller (``codegen.implement.fixedpoint``) and the E2E
receiver twin (:mod:`hil.can.e2e`). Every ForceCmd must be one of

* ``u = ctrl(y)``: the controller stepped with the frame's sample when the frame is genuine and
  fresh, else with the last sample used (``y_held``: what the firmware does with a rejected frame);
* ``u = toward_zero(u_prev, ceil(Fmax / n))``, ``n = floor(20 ms / T)``: the fail-safe ramp;
* after the ramp, ``u = ctrl_reset(y)``: ACTIVE again with the controller state reset.

In bus silence the ECU runs the periods on its own timer once its watchdog trips: those
ForceCmds answer no frame and must be the ramp (or, with the interface down, cannot be seen:
the first answer after it must then be the ramp's end, 0).

Anything else is a violation; a ForceCmd computed from a frame the injector marked as not to be
used (corrupted, replayed, late, another node's) is one of those: it "changed the force as if good".
"""

from __future__ import annotations

import random
from collections.abc import Callable
from dataclasses import dataclass, field, replace

from hil.can.e2e import COUNTER_MODULUS, MAX_COUNTER, E2EReceiver, E2ESender, protect

SENSOR_ID = 0x100
SECOND_NODE_DATA_ID = 0x101  # the masquerading node protects its frames for its own data ID
FLOOD_ID = 0x010             # higher priority than every frame of the protocol
FLOOD_PER_PERIOD = 10
RAMP_TIME_S = 0.020
RECOVERY_PERIODS = 50
MAX_DETECTION_PERIODS = 3
OVERRUN_FLAG = "loop_overrun"  # the ECU's own step time on a shared emulated CPU, not a fault


@dataclass(frozen=True)
class Frame:
    """One frame put on the bus in a period.

    ``good``: the genuine, fresh sample of this period, which the ECU must use; False for every
    frame it must not use. ``y``: the raw sensor counts it carries (None: not a sensor sample).
    """

    data: bytes
    y: tuple[int, int] | None = None
    good: bool = True
    can_id: int = SENSOR_ID
    node: str = "bench"
    extended: bool = False
    remote: bool = False

    @property
    def answered(self) -> bool:
        """The ECU answers every standard-ID data frame 0x100 (good or not) with one ForceCmd."""
        return self.can_id == SENSOR_ID and not self.extended and not self.remote

    def bad(self, **changes) -> Frame:
        """This frame marked as not to be used, with ``changes`` (dataclass fields) applied."""
        return replace(self, good=False, **changes)


def corrupt(data: bytes, byte: int = 3, bit: int = 2) -> bytes:
    """``data`` with one payload bit flipped (a bit error the CRC must catch)."""
    out = bytearray(data)
    out[byte] ^= 1 << bit
    return bytes(out)


# A sample far from the road's, inside the DBC range (only E2E can refuse it): 0.04 m, 38.7 m/s².
POISON = bytes([0, 0, 0xA0, 0x0F, 0x80, 0x4B, 0, 0])


@dataclass(frozen=True)
class FaultKind:
    """One row of the matrix: what is injected, what the firmware's rules expect.

    ``plan(inj, i, genuine)`` gives the frames of period ``i`` after the onset (``i >= 0``).
    ``span``: periods the fault occupies; the first clean period is ``onset + span``.
    ``trip``: the period (after the onset) at which the rules require FAILSAFE (None: no
    fail-safe). ``watchdog``: FAILSAFE comes from the ECU's bus-silence watchdog (wall clock).
    ``actions``: {period offset: action} run before that period's frames.
    ``rejected``: frames the ECU must count as rejected (None: not comparable, new process).
    ``informational``: a known limit of the protocol, reported, not part of the pass count.
    """

    name: str
    injected: str
    expected: str
    plan: Callable[[Injector, int, Frame], list[Frame]]
    span: int
    trip: int | None = None
    flag: str | None = None
    watchdog: bool = False
    actions: dict[int, str] = field(default_factory=dict)
    rejected: int | None = 0
    missed: int | None = 0
    not_delivered: int = 0
    dead: tuple[int, int] | None = None  # [from, to) periods with no ECU process
    informational: bool = False

    @property
    def failsafe(self) -> bool:
        return self.trip is not None or self.watchdog


class Injector:
    """Per-run state of one fault kind: the bench's E2E sender, held and past frames."""

    def __init__(self, kind: FaultKind, sender: E2ESender, *, onset: int | None = None,
                 seed: int = 0):
        self.kind, self.sender, self.onset = kind, sender, onset
        self.rng = random.Random(seed)
        self.held: list[tuple[int, Frame]] = []  # (release period offset, frame)
        self.history: list[Frame] = []
        self.second = E2ESender(SECOND_NODE_DATA_ID)

    def frames(self, k: int, payload: bytes, y: tuple[int, int]) -> list[Frame]:
        """The frames on the bus in period ``k`` for the genuine (unprotected) ``payload``.

        Until :attr:`onset` is set (the runner picks it), every period is clean.
        """
        i = None if self.onset is None else k - self.onset
        if i == 0 and self.kind.name == "counter-jump":
            self.sender.counter = (self.sender.counter + 5) % 15  # 5 counter values skipped
        genuine = Frame(self.sender.protect(payload), y)
        self.history.append(genuine)
        if i is not None and 0 <= i < self.kind.span:
            return self.kind.plan(self, i, genuine)
        return [*self.release(i, flush=True), genuine] if self.held else [genuine]

    def actions(self, k: int) -> str | None:
        return None if self.onset is None else self.kind.actions.get(k - self.onset)

    def hold(self, release: int, frame: Frame) -> None:
        self.held.append((release, frame))

    def release(self, i: int, flush: bool = False) -> list[Frame]:
        due = [f for r, f in self.held if flush or r <= i]
        self.held = [(r, f) for r, f in self.held if not (flush or r <= i)]
        return due

    def old(self, age: int) -> Frame:
        """The genuine frame sent ``age`` periods before the newest one, replayed unchanged."""
        return self.history[-1 - age].bad()

    def impostor(self) -> Frame:
        """A second node's frame on 0x100, E2E-protected for its own data ID."""
        return Frame(self.second.protect(POISON), good=False, node="second")


def _drop(inj, i, g):
    return []


def _delay(inj, i, g):
    inj.hold(5, g)
    return inj.release(i)


def _jitter(inj, i, g):
    # A FIFO with a random delay of 0..2 periods: frames of one sender never overtake each other.
    last = max((r for r, _ in inj.held), default=i)
    inj.hold(max(last, i + inj.rng.randint(0, 2)), g)
    return inj.release(i)


def _reordered(inj, i, g):
    if i == 0:
        inj.hold(1, g.bad())
        return []
    return [g, *inj.release(i)]


def _every_other(make):
    """The fault frame in periods 0, 2, 4, 6 and the genuine one in between."""
    def plan(inj, i, g):
        return make(inj, g) if i % 2 == 0 else [g]
    return plan


def _unknown_ids(inj, i, g):
    return [g, Frame(POISON, good=False, can_id=0x101), Frame(POISON, good=False, can_id=0x0FF),
            Frame(POISON, good=False, extended=True), Frame(b"", good=False, remote=True)]


def _flood(inj, i, g):
    junk = Frame(bytes(8), good=False, can_id=FLOOD_ID, node="second")
    return [junk] * (FLOOD_PER_PERIOD // 2) + [g] + [junk] * (FLOOD_PER_PERIOD // 2)


SILENT = 30  # periods of bus silence (stall, interface down); wall clock >= 1.5 watchdogs
DEAD = 20    # periods without an ECU process

KINDS: dict[str, FaultKind] = {k.name: k for k in (
    FaultKind("loss-single", "1 SensorFrame not sent",
              "counted in MissedFrames; no fail-safe; force held one period",
              _drop, span=1, missed=1, not_delivered=1),
    FaultKind("loss-burst", "3 consecutive SensorFrames not sent",
              "next frame WRONG_SEQUENCE: FAILSAFE (sequence), ramp to 0 in 20 ms, "
              "ACTIVE after 50 good periods",
              lambda inj, i, g: [] if i < 3 else [g.bad()], span=4, trip=2,
              flag="sequence_errors", rejected=1, not_delivered=3),
    FaultKind("delay", "5 frames held back, then delivered together, in order",
              "no fault (counters consecutive; the triggered ECU sees no gap); every "
              "sample used", _delay, span=6),
    FaultKind("jitter", "60 frames each delayed 0..2 periods (FIFO)",
              "no fault; every sample used", _jitter, span=60),
    FaultKind("late-reordered", "a frame delivered after its successor",
              "successor OK_SOME_LOST (used); the late one WRONG_SEQUENCE: rejected, FAILSAFE",
              _reordered, span=2, trip=1, flag="sequence_errors", rejected=1, missed=1),
    FaultKind("duplicate", "one frame sent twice",
              "the copy REPEATED: rejected, step on the held sample; no fail-safe",
              lambda inj, i, g: [g, g.bad()], span=1, rejected=1),
    FaultKind("duplicate-burst", "4 copies in 7 periods",
              "the 4th REPEATED in 16: FAILSAFE (repeated)",
              _every_other(lambda inj, g: [g, g.bad()]), span=7, trip=6,
              flag="repeated_frames", rejected=4),
    FaultKind("replay", "a frame from 20 periods earlier sent again",
              "WRONG_SEQUENCE: rejected, FAILSAFE (sequence)",
              lambda inj, i, g: [g, inj.old(20)], span=1, trip=0, flag="sequence_errors",
              rejected=1),
    FaultKind("replay-wrap", "a frame from 14 periods earlier sent again",
              "E2E Profile 1 blind spot: its counter is the next one (4-bit counter, mod 15), "
              "so it is used once; the genuine successor is then REPEATED and rejected",
              lambda inj, i, g: [g, inj.old(14)], span=1, rejected=1, informational=True),
    FaultKind("crc-single", "one payload bit flipped",
              "WRONG_CRC: rejected, step on the held sample; no fail-safe",
              lambda inj, i, g: [g.bad(data=corrupt(g.data))], span=1, rejected=1),
    FaultKind("crc-burst", "payload bit flips in 4 of 7 frames",
              "the 4th wrong CRC in 16: FAILSAFE (crc)",
              _every_other(lambda inj, g: [g.bad(data=corrupt(g.data))]), span=7, trip=6,
              flag="crc_errors", rejected=4),
    FaultKind("counter-jump", "alive counter advanced by 6 (5 values skipped)",
              "WRONG_SEQUENCE: rejected, FAILSAFE (sequence)",
              lambda inj, i, g: [g.bad()], span=1, trip=0, flag="sequence_errors", rejected=1),
    FaultKind("wrong-dlc", "one frame with DLC 7",
              "WRONG_CRC: rejected, step on the held sample; no fail-safe",
              lambda inj, i, g: [g.bad(data=g.data[:7])], span=1, rejected=1),
    FaultKind("unknown-id", "10 periods of extra frames on 0x101, 0x0FF, extended 0x100, "
              "remote 0x100", "ignored (kernel filter): no answer, no count, no effect",
              _unknown_ids, span=10),
    FaultKind("masquerade", "a second node on 0x100 (its own data ID) in 4 of 7 periods",
              "WRONG_CRC each; the 4th in 16: FAILSAFE (crc)",
              _every_other(lambda inj, g: [g, inj.impostor()]), span=7, trip=6,
              flag="crc_errors", rejected=4),
    FaultKind("flood", f"{FLOOD_PER_PERIOD} frames of id {FLOOD_ID:#05x} per period for 50 "
              "periods from a second node", "ignored: no effect (vcan has no arbitration)",
              _flood, span=50),
    FaultKind("stall", f"no frame for {SILENT} periods (and > the watchdog)",
              "watchdog: FAILSAFE (sensor timeout) and an EcuStatus at once, then the ramp "
              "to 0 on the ECU's own timer, one ForceCmd per period; ACTIVE after 50 good "
              "periods", _drop, span=SILENT, watchdog=True, flag="sensor_timeout",
              not_delivered=SILENT, missed=None, actions={0: "silence"}),
    FaultKind("iface-down-up", f"interface down for {SILENT} periods (> the watchdog), then up",
              "ECU keeps running; watchdog FAILSAFE (sensor timeout) and the ramp on its own "
              "timer (unseen: its frames cannot leave), so 0 at the first answer after up; "
              "recovers after up", _drop, span=SILENT, watchdog=True, flag="sensor_timeout",
              not_delivered=SILENT, missed=None, actions={0: "down", SILENT: "up"}),
    FaultKind("ecu-restart", f"ECU process killed (SIGKILL), restarted {DEAD} periods later",
              "no ForceCmd while dead (actuator holds); the new ECU starts in INIT and is "
              "ACTIVE on its first frame, controller from x = 0",
              lambda inj, i, g: [g], span=DEAD, rejected=None, missed=None,
              actions={0: "kill", DEAD: "start"}, dead=(0, DEAD)),
)}


# --------------------------------------------------------------------------------------------
# Judgement


def restart_refusals(receiver: E2EReceiver | None) -> int | None:
    """ForceCmds an actuator's ``E2E_P01Check`` in state ``receiver`` refuses from an ECU that
    restarted its alive counter at 0 (None: no receiver state known).

    Profile 1: a new counter that follows on is OK (or OK_SOME_LOST within MaxDeltaCounter);
    the same counter is REPEATED, then the next one follows on; any other jump is WRONG_SEQUENCE,
    which re-bases the counter, and the next SyncCounterInit frames are SYNC: refused too.
    """
    if receiver is None:
        return None
    twin = replace(receiver)
    for counter in range(COUNTER_MODULUS + MAX_COUNTER + 2):
        if twin.check(protect(twin.can_id, bytes(8), counter % COUNTER_MODULUS)).accepted:
            return counter
    return None


def toward_zero(force: int, step: int) -> int:
    """The firmware's ramp: ``force`` moved towards 0 by ``step`` (never past it)."""
    if force > step:
        return force - step
    if force < -step:
        return force + step
    return 0


def ramp_step_raw(force_limit_raw: int, period_s: float) -> int:
    """ceil(Fmax / n) with n = floor(20 ms / T) (at least 1): zero within 20 ms from any force."""
    n = max(1, int(round(RAMP_TIME_S * 1e6)) // int(round(period_s * 1e6)))
    return -(-force_limit_raw // n)


@dataclass
class Delivered:
    """A frame that reached the bus: the period, whether it was after an ECU restart, and the
    raw force of its ForceCmd (None: no answer, or one the bench's E2E check refused).

    ``frame`` None: a ForceCmd of the ECU's own period in bus silence (``at_s``: its kernel
    receive time after the last frame sent), or with ``answer`` None too, the own periods the
    bench could not see (the interface was down).
    """

    period: int
    frame: Frame | None
    answer: int | None = None
    restart: bool = False
    at_s: float | None = None


@dataclass
class Record:
    """What one run of a kind saw: per period the applied force, every answered frame, and the
    EcuStatus reports with the period they arrived in."""

    onset: int
    periods: int
    applied: list[float] = field(default_factory=list)
    delivered: list[Delivered] = field(default_factory=list)
    statuses: list[tuple[int, dict]] = field(default_factory=list)
    silence_detect_s: float | None = None  # watchdog: last answer -> FAILSAFE EcuStatus (wall)
    silence_s: float | None = None  # watchdog: last answer before -> first frame after (wall)
    last_answer_delay_s: float | None = None  # the last frame's send -> its answer
    restart_rx: E2EReceiver | None = None  # the actuator's ForceCmd check when the ECU restarted
    refused: int = 0  # ForceCmd the bench's (the actuator's) E2E check refused
    bench_e2e_errors: int = 0
    ecu_exit: list[int] = field(default_factory=list)


def _replay_shadow(record: Record, controller, ramp_step: int) -> dict:
    """Walk the answers with the model of the module docstring.

    Returns the violations, the number of answers compared, and every fail-safe episode as
    ``{"start", "zero", "back", "steps"}`` (indices into ``record.delivered``: first ramped
    answer, first zero, first answer of the reset controller; the ramp's steps, raw).
    """
    twin = E2EReceiver(SENSOR_ID)
    phase, prev, held = "active", None, None
    out = {"violations": [], "episodes": [], "compared": 0, "restart_at": None,
           "restart_back": None}
    def ramp_on(n, d):
        """In the ramp: one more step of it, or (False) not the ramp."""
        episode = out["episodes"][-1]
        if prev is None:  # after a refused answer: at zero the ramp stays there
            return episode["zero"] is not None and d.answer == 0
        if d.answer != toward_zero(prev, ramp_step):
            return False
        if episode["zero"] is None:
            episode["steps"].append(abs(d.answer - prev))
            if d.answer == 0:
                episode["zero"] = n
        return True

    def open_episode(n, d):
        out["episodes"].append({"start": n, "zero": n if d.answer == 0 else None, "back": None,
                                "steps": [abs(d.answer - prev)]})

    for n, d in enumerate(record.delivered):
        f = d.frame
        if f is None:  # the ECU's own period in bus silence: only the ramp may come
            if d.answer is None:  # unseen (interface down): the ramp ran out in the silence
                if phase == "active":
                    phase = "ramp"
                    twin.reset()
                    out["episodes"].append({"start": n, "zero": n, "back": None, "steps": [],
                                            "unseen": True})
                prev = 0
                continue
            out["compared"] += 1
            if phase == "active" and prev is not None and d.answer == toward_zero(prev, ramp_step):
                phase = "ramp"
                twin.reset()
                open_episode(n, d)
            elif phase == "active" or not ramp_on(n, d):
                out["violations"].append(f"period {d.period}: an own ForceCmd in the silence "
                                         f"is not the ramp (ECU {d.answer}, from {prev})")
            prev = d.answer
            continue
        if d.restart:
            controller.reset()
            twin.reset()
            phase, prev, held = "active", None, None
            out["restart_at"] = n
        status = twin.check(f.data)
        fresh = f.good and status.accepted and f.y is not None
        if phase == "active":
            y = f.y if fresh else held
            predicted = controller.step(*y) if y is not None else 0
            if fresh:
                held = f.y
            if d.answer is None:
                prev = None
                continue
            out["compared"] += 1
            if d.answer == predicted:
                if out["restart_at"] is not None and out["restart_back"] is None:
                    out["restart_back"] = n  # the restarted ECU's controller answers
            elif prev is not None and d.answer == toward_zero(prev, ramp_step):
                phase = "ramp"
                twin.reset()  # the firmware re-synchronises its receiver on entering FAILSAFE
                open_episode(n, d)
            else:
                what = ("a frame not to be used changed the force as if good" if not f.good
                        else "force differs from the controller")
                out["violations"].append(f"period {d.period}: {what} (ECU {d.answer}, "
                                         f"model {predicted}, from {prev})")
        else:
            episode = out["episodes"][-1]
            if fresh:
                held = f.y
            if d.answer is None:
                prev = None
                continue
            out["compared"] += 1
            if not ramp_on(n, d):
                controller.reset()
                predicted = controller.step(*f.y) if fresh else None
                if d.answer == predicted:
                    phase, episode["back"] = "active", n
                else:
                    out["violations"].append(f"period {d.period}: neither the ramp nor the reset "
                                             f"controller (ECU {d.answer}, from {prev})")
        prev = d.answer
    return out


def judge(kind: FaultKind, record: Record, controller, *, force_limit_raw: int, force_scale: float,
          period_s: float, watchdog_s: float) -> dict:
    """Measured figures and the verdict of one kind (the criteria of docs/bench.md).

    ``controller`` is a fresh bit-exact model of the firmware's controller (``step(defl_raw,
    acc_raw) -> raw force``, ``reset()``).
    """
    step = ramp_step_raw(force_limit_raw, period_s)
    shadow = _replay_shadow(record, controller, step)
    dl = record.delivered
    onset, end = record.onset, record.onset + kind.span
    answers = [d.answer for d in dl if d.answer is not None]
    fmax = force_limit_raw * force_scale

    def period_of(n):
        return None if n is None else dl[n].period

    early = [e for e in shadow["episodes"] if dl[e["start"]].period < onset]
    late = [e for e in shadow["episodes"] if dl[e["start"]].period >= onset]
    episode = late[0] if late else {"start": None, "zero": None, "back": None, "steps": []}
    if kind.dead is not None:
        episode["back"] = shadow["restart_back"]
    ramp_p, zero_p, back_p = (period_of(episode[k]) for k in ("start", "zero", "back"))
    # During the fault: from the onset to the return to ACTIVE, or over the fault's span.
    window = record.applied[onset:(back_p if back_p is not None else end)]
    before = [s for p, s in record.statuses if p < onset]
    after = [s for p, s in record.statuses if p >= onset]
    base = before[-1] if before else None
    last = record.statuses[-1][1] if record.statuses else None
    modes = [s["mode"] for s in after]
    flags = sorted({f for s in after for f in s["faults"]} - {OVERRUN_FLAG})
    answered = [d for d in dl if d.frame is not None and d.frame.answered]
    own = [d for d in dl if d.frame is None and d.answer is not None]
    unseen = any(d.frame is None and d.answer is None for d in dl)  # own periods, bus down
    own_zero = next((d for d in own if d.answer == 0), None)
    lost = sum(1 for d in answered if d.answer is None) - record.refused
    expected_lost = 0
    if kind.dead is not None:
        expected_lost = sum(1 for d in answered if onset + kind.dead[0] <= d.period
                            < onset + kind.dead[1])
    counts_comparable = base is not None and last is not None and kind.rejected is not None
    measured = {
        "failsafe": ramp_p is not None,
        "time_to_failsafe_periods": (None if ramp_p is None or kind.trip is None
                                     else ramp_p - (onset + kind.trip)),
        "silence_to_failsafe_ms": (None if record.silence_detect_s is None or unseen
                                   else round(1e3 * record.silence_detect_s, 1)),
        "silence_to_first_ramp_ms": round(1e3 * own[0].at_s, 1) if own else None,
        "silence_to_zero_ms": round(1e3 * own_zero.at_s, 1) if own_zero else None,
        "silence_ms": None if record.silence_s is None else round(1e3 * record.silence_s, 1),
        "last_frame_to_answer_ms": (None if record.last_answer_delay_s is None
                                    else round(1e3 * record.last_answer_delay_s, 1)),
        "own_period_force_cmds": len(own),
        "force_at_onset_N": round(record.applied[onset - 1], 1) if onset > 0 else 0.0,
        "max_abs_force_N": round(max((abs(f) for f in window), default=0.0), 1),
        "ramp_max_step_N": (round(max(episode["steps"]) * force_scale, 1)
                            if episode["steps"] else None),
        "ramp_periods": (None if ramp_p is None or zero_p is None
                         else episode["zero"] - episode["start"] + 1),
        "failsafe_episodes": len(late),
        "failsafe_before_onset": len(early),
        "recovery_periods": (None if back_p is None
                             else back_p - (onset + kind.dead[1] if kind.dead else end) + 1),
        "status_modes": sorted(set(modes), key=modes.index),
        "status_flags": flags,
        "rejected_frames": (last["rejected_frames"] - base["rejected_frames"]
                            if counts_comparable else None),
        "missed_frames": (last["missed_frames"] - base["missed_frames"]
                          if base is not None and last is not None and kind.dead is None
                          else None),
        "frames_not_delivered": kind.not_delivered,
        "frames_lost": lost,
        "force_cmds_refused": record.refused,
        "bench_e2e_errors": record.bench_e2e_errors,
        "answers_checked": shadow["compared"],
        "ecu_exit": record.ecu_exit,
        "violations": shadow["violations"],
    }
    checks = {
        "no_failsafe_before_onset": not early,
        "force_within_limit": all(abs(a) <= force_limit_raw for a in answers)
        and all(abs(f) <= fmax + 1e-9 for f in record.applied),
        "no_bad_frame_used": not any("as if good" in v for v in shadow["violations"]),
        "forces_as_specified": not shadow["violations"],
        "no_crash": bool(record.ecu_exit) and all(c == 0 for c in record.ecu_exit),
        "frames_lost_as_expected": lost == expected_lost,
        "active_at_end": last is not None and last["mode"] == "ACTIVE"
        and not set(last["faults"]) - {OVERRUN_FLAG},
    }
    if kind.rejected is not None:
        checks["rejected_as_expected"] = measured["rejected_frames"] == kind.rejected
    if kind.missed is not None:
        checks["missed_as_expected"] = measured["missed_frames"] == kind.missed
    elif kind.watchdog and own and not unseen:
        # every own period is one without a frame, and each sent one ForceCmd
        checks["missed_as_expected"] = measured["missed_frames"] == len(own)
    if kind.failsafe:
        checks["one_failsafe"] = len(late) == 1
        checks["failsafe_flag"] = kind.flag in flags and (
            "FAILSAFE" in modes or "RECOVERY" in modes)
        checks["ramp_to_zero_in_20ms"] = (measured["ramp_periods"] is not None
                                          and measured["ramp_periods"] * period_s
                                          <= RAMP_TIME_S + 1e-9)
        checks["recovery_after_50"] = measured["recovery_periods"] == RECOVERY_PERIODS
        if kind.watchdog:
            # FAILSAFE (its EcuStatus) and the first ramped ForceCmd within 3 periods of the
            # timeout, 0 within 20 ms more; with the interface down neither can reach the bus,
            # and the silence must have outlasted the ramp (the first answer after it: 0).
            limit = watchdog_s + MAX_DETECTION_PERIODS * period_s
            if not unseen:
                checks["watchdog_in_time"] = (
                    record.silence_detect_s is not None and record.silence_detect_s <= limit
                    and bool(own) and own[0].at_s <= limit)
                checks["ramp_to_zero_in_20ms"] = (
                    checks["ramp_to_zero_in_20ms"] and own_zero is not None
                    and own_zero.at_s <= limit + RAMP_TIME_S + 1e-9)
            else:  # the EcuStatus after up says FAILSAFE, but when it tripped cannot be seen
                checks["ramp_to_zero_in_20ms"] = (episode.get("unseen", False)
                                                  and record.silence_s is not None
                                                  and record.silence_s >= limit + RAMP_TIME_S)
        else:
            checks["failsafe_within_3_periods"] = (
                measured["time_to_failsafe_periods"] is not None
                and 0 <= measured["time_to_failsafe_periods"] <= MAX_DETECTION_PERIODS)
    else:
        checks["no_failsafe"] = not late and "FAILSAFE" not in modes
        if kind.dead is not None:
            # The restarted ECU answers with its controller from its first frame; the actuator
            # accepts it once its own E2E_P01Check does, which the twin of that check, in the
            # state the old ECU left it, tells: the refusals and then the first accepted one.
            refusals = restart_refusals(record.restart_rx)
            measured["expected_refusals_at_restart"] = refusals
            checks["active_at_restart"] = (refusals is not None
                                           and measured["recovery_periods"] == refusals + 1
                                           and record.refused == refusals)
    return {"kind": kind.name, "injected": kind.injected, "expected": kind.expected,
            "informational": kind.informational, "onset_period": onset,
            "measured": measured, "checks": checks, "passed": all(checks.values())}
