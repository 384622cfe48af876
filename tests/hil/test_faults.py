"""The fault injector and the judgement of the ECU's reaction, on the host (no bus).

The injection plans are run over a stream of genuine frames and checked against what each kind
claims (frames withheld, order kept, every frame marked "not to be used" refused by the E2E
receiver); the judgement is fed ECU answers made by the firmware's rules (controller, 20 ms ramp,
reset after 50 good periods) and then answers that break one rule each, which it must catch.
"""

from __future__ import annotations

import pytest

from hil import cli
from hil.can.e2e import E2EReceiver, E2ESender, E2EStatus
from hil.can.fault_matrix import MatrixError, format_table, select
from hil.can.faults import (
    KINDS,
    RECOVERY_PERIODS,
    Delivered,
    Injector,
    Record,
    judge,
    ramp_step_raw,
    restart_refusals,
    toward_zero,
)

ONSET = 20
LIMIT_RAW, SCALE, T = 15000, 0.1, 0.001


def payload(k: int) -> bytes:
    return bytes([0, 0, k & 0xFF, 0, 0, 0, 0, 0])


def stream(kind, periods=None):
    """(period, frame) of everything the injector puts on the bus, and the genuine frames."""
    sender = E2ESender(0x100)
    inj = Injector(kind, sender, onset=ONSET, seed=1)
    periods = periods or ONSET + kind.span + 10
    out = [(k, f) for k in range(periods) for f in inj.frames(k, payload(k), (k, -k))]
    return out, inj.history


@pytest.mark.parametrize("name", list(KINDS))
def test_injection_plan_does_what_the_kind_says(name):
    kind = KINDS[name]
    out, genuine = stream(kind)
    delivered_good = [f for _, f in out if f.good]
    # Frames withheld: as declared; genuine frames are never overtaken by later genuine ones.
    sent_samples = {f.y for _, f in out if f.y is not None}  # corrupted copies keep theirs
    withheld = [g for g in genuine if g.y not in sent_samples]
    assert len(withheld) == kind.not_delivered, name
    ys = [f.y[0] for f in delivered_good]
    assert ys == sorted(ys), "genuine samples arrive in order"
    assert all(p >= f.y[0] for p, f in out if f.good), "no genuine frame arrives early"
    # Before and after the fault: exactly one genuine frame per period.
    assert [f.y[0] for p, f in out if p < ONSET] == list(range(ONSET))
    # Every frame marked "not to be used" that reaches the ECU is refused by the E2E receiver,
    # which has seen everything before it (no trip has reset it yet).
    rx = E2EReceiver(0x100)
    statuses = [(f, rx.check(f.data)) for _, f in out if f.answered]
    bad = [(f, s) for f, s in statuses if not f.good]
    if name == "replay-wrap":  # the documented limit of a 4-bit counter
        assert [s for _, s in bad] == [E2EStatus.OK]
        after = statuses[[f for f, _ in statuses].index(bad[0][0]) + 1]
        assert after[1] is E2EStatus.REPEATED
    else:
        assert all(not s.accepted for _, s in bad), [(f, s) for f, s in bad if s.accepted]
    if kind.rejected:
        assert len(bad) == kind.rejected, name
    # Frames the ECU never answers (other ids, extended, remote) come only with the kinds
    # that are about them.
    unanswered = [f for _, f in out if not f.answered]
    assert bool(unanswered) == (name in ("unknown-id", "flood"))


def test_jitter_and_delay_deliver_every_frame_late_not_lost():
    for name in ("delay", "jitter"):
        out, genuine = stream(KINDS[name])
        assert [f.data for _, f in out] == [g.data for g in genuine]
        assert any(p > f.y[0] for p, f in out), f"{name}: some frame must be late"


def test_counter_jump_skips_five_counters():
    out, _ = stream(KINDS["counter-jump"])
    counters = [f.data[1] & 0x0F for p, f in out if p in (ONSET - 1, ONSET)]
    assert (counters[1] - counters[0]) % 15 == 6


def test_ramp_step_reaches_zero_in_20_ms():
    step = ramp_step_raw(LIMIT_RAW, T)
    assert step == 750
    f, n = LIMIT_RAW, 0
    while f:
        f, n = toward_zero(f, step), n + 1
    assert n == 20
    assert toward_zero(-100, step) == 0 and toward_zero(-1000, step) == -250
    assert ramp_step_raw(15001, T) == 751  # ceil: still zero within 20 periods
    assert ramp_step_raw(LIMIT_RAW, 0.03) == LIMIT_RAW  # a period longer than the ramp


class Leaky:
    """A small integer controller with state, standing in for the fixed-point tables."""

    def __init__(self):
        self.s = 0

    def reset(self):
        self.s = 0

    def step(self, defl, acc):
        self.s = (self.s * 7) // 8 + 40 * defl - 3 * acc
        return max(-LIMIT_RAW, min(LIMIT_RAW, self.s))


WATCHDOG_S = 0.4


def own_periods(start, *, n=25, at=WATCHDOG_S + 0.0005, ramp_step=750, hold=False):
    """The ECU's own ForceCmds after its watchdog trips: the ramp from ``start``, one a period."""
    out, force = [], start
    for i in range(n):
        force = force if hold else toward_zero(force, ramp_step)
        out.append(Delivered(ONSET + 20, None, answer=force, at_s=at + i * T))
    return out


def ecu_answers(kind, out, *, recovery=RECOVERY_PERIODS, ramp_step=750, use_bad=False,
                silence=None):
    """Answers by the firmware's rules for the frames of ``out``; the trip at the kind's.

    Watchdog kinds: ``silence(prev)`` gives what the bus shows of the ECU's own periods in the
    silence (default: the ramp from the last force, or for the interface down, the unseen mark).
    """
    ctrl, held, prev = Leaky(), None, 0
    delivered = [Delivered(p, f) for p, f in out if f.answered]
    trip_period = None if kind.trip is None else ONSET + kind.trip
    first_clean = ONSET + kind.span
    mode, good_run = "active", 0
    if silence is None:
        def silence(prev):
            down = "down" in kind.actions.values()
            return [Delivered(first_clean, None)] if down else own_periods(prev)
    answers = []
    for d in delivered:
        f = d.frame
        if kind.watchdog and mode == "active" and d.period >= first_clean and good_run == 0:
            mode = "failsafe"  # the watchdog tripped in the silence before this frame
            own = silence(prev)
            answers += own
            prev = next((o.answer for o in reversed(own) if o.answer is not None), 0)
        answers.append(d)
        if mode == "active" and trip_period is not None and d.period == trip_period \
                and d is [x for x in delivered if x.period == trip_period][-1]:
            mode = "failsafe"
            d.answer = prev = toward_zero(prev, ramp_step)
            continue
        if mode == "active":
            if f.good or use_bad and f.y is not None:
                held = f.y
            d.answer = prev = ctrl.step(*held)
        elif d.period < first_clean:
            d.answer = prev = toward_zero(prev, ramp_step)
        else:
            good_run += 1
            if good_run == recovery:
                mode, held = "active", f.y
                ctrl.reset()
                d.answer = prev = ctrl.step(*held)
            else:
                d.answer = prev = toward_zero(prev, ramp_step)
    return answers


def status(mode, faults=(), rejected=0, missed=0):
    return {"mode": mode, "faults": list(faults), "rejected_frames": rejected,
            "missed_frames": missed}


def record_for(kind, delivered, periods, *, rejected=None, exit_codes=(0,)):
    rec = Record(onset=ONSET, periods=periods, delivered=delivered,
                 applied=[0.0] * periods, ecu_exit=list(exit_codes))
    for d in delivered:
        if d.answer is not None:
            rec.applied[d.period] = d.answer * SCALE
    rejected = kind.rejected if rejected is None else rejected
    own = sum(1 for d in delivered if d.frame is None and d.answer is not None)
    rec.statuses = [(ONSET - 1, status("ACTIVE")),
                    (ONSET + kind.span, status("FAILSAFE" if kind.failsafe else "ACTIVE",
                                               [kind.flag] if kind.flag else [])),
                    (periods - 1, status("ACTIVE", rejected=rejected,
                                         missed=kind.missed or own))]
    if kind.watchdog:
        rec.silence_s = WATCHDOG_S + 0.1
        rec.silence_detect_s = None if "down" in kind.actions.values() else WATCHDOG_S + 0.0004
    return rec


def run_judge(kind, rec):
    return judge(kind, rec, Leaky(), force_limit_raw=LIMIT_RAW, force_scale=SCALE,
                 period_s=T, watchdog_s=WATCHDOG_S)


@pytest.mark.parametrize("name", ["crc-burst", "replay", "masquerade", "duplicate-burst",
                                  "counter-jump", "late-reordered"])
def test_judge_passes_the_firmware_rules_and_catches_each_break(name):
    kind = KINDS[name]
    periods = ONSET + kind.span + RECOVERY_PERIODS + 10
    out, _ = stream(kind, periods)
    # A start that makes the force large, so the ramp is visible.
    out = [(p, f if p >= ONSET or not f.good else f.__class__(f.data, (300 + p, 0)))
           for p, f in out]

    good = run_judge(kind, record_for(kind, ecu_answers(kind, out), periods))
    assert good["passed"], good["checks"]
    m = good["measured"]
    assert m["time_to_failsafe_periods"] == 0
    assert m["ramp_periods"] <= 20 and m["recovery_periods"] == RECOVERY_PERIODS
    assert m["ramp_max_step_N"] == 75.0

    late = run_judge(kind, record_for(kind, ecu_answers(kind, out, recovery=49), periods))
    assert not late["checks"]["recovery_after_50"]

    slow = run_judge(kind, record_for(kind, ecu_answers(kind, out, ramp_step=700), periods))
    assert not slow["checks"]["forces_as_specified"]

    crashed = run_judge(kind, record_for(kind, ecu_answers(kind, out), periods,
                                         exit_codes=(3,)))
    assert not crashed["checks"]["no_crash"]

    miscounted = run_judge(kind, record_for(kind, ecu_answers(kind, out), periods,
                                            rejected=kind.rejected - 1))
    assert not miscounted["checks"]["rejected_as_expected"]


def test_judge_catches_a_bad_frame_used_as_good():
    kind = KINDS["crc-single"]  # no fail-safe: the corrupted frame's sample must not be used
    periods = ONSET + 30
    out, _ = stream(kind, periods)
    fine = run_judge(kind, record_for(kind, ecu_answers(kind, out), periods))
    assert fine["passed"], fine["checks"]
    used = run_judge(kind, record_for(kind, ecu_answers(kind, out, use_bad=True), periods))
    assert not used["checks"]["no_bad_frame_used"]
    assert "as if good" in used["measured"]["violations"][0]


def test_judge_catches_a_force_beyond_the_limit():
    kind = KINDS["loss-single"]
    periods = ONSET + 30
    out, _ = stream(kind, periods)
    rec = record_for(kind, ecu_answers(kind, out), periods, rejected=0)
    rec.applied[ONSET + 3] = 1500.1
    result = run_judge(kind, rec)
    assert not result["checks"]["force_within_limit"]


def test_selection_table_and_cli_errors(capsys):
    assert [k.name for k in select("crc-burst, replay")] == ["crc-burst", "replay"]
    assert len(select(None)) == len(KINDS)
    with pytest.raises(MatrixError, match="unknown \\['nope'\\]"):
        select("crc-burst,nope")
    assert cli.main(["faults", "--kinds", "nope"]) == 2
    assert "--kinds: unknown ['nope']" in capsys.readouterr().err
    kind = KINDS["crc-burst"]
    periods = ONSET + kind.span + RECOVERY_PERIODS + 10
    out, _ = stream(kind, periods)
    result = run_judge(kind, record_for(kind, ecu_answers(kind, out), periods))
    table = format_table({"results": [result]})
    assert table.splitlines()[2].startswith("| crc-burst | 0 |")
    assert table.rstrip().endswith("| pass |")


def test_watchdog_kinds_judged_on_the_ramp_of_the_ecus_own_periods():
    kind = KINDS["stall"]
    periods = ONSET + kind.span + RECOVERY_PERIODS + 10
    out, _ = stream(kind, periods)
    out = [(p, f if p >= ONSET or not f.good else f.__class__(f.data, (300 + p, 0)))
           for p, f in out]

    def judged(**options):
        return run_judge(kind, record_for(kind, ecu_answers(kind, out, **options), periods))

    result = judged()
    assert result["passed"], result["checks"]
    m = result["measured"]
    assert m["recovery_periods"] == RECOVERY_PERIODS and m["silence_to_first_ramp_ms"] == 400.5
    assert m["ramp_max_step_N"] == 75.0 and m["ramp_periods"] <= 20
    assert m["own_period_force_cmds"] == 25

    rec = record_for(kind, ecu_answers(kind, out), periods)
    rec.silence_detect_s = 0.5  # the FAILSAFE report late
    assert not run_judge(kind, rec)["checks"]["watchdog_in_time"]
    rec.silence_detect_s = None  # no FAILSAFE report although the bus was up
    assert not run_judge(kind, rec)["checks"]["watchdog_in_time"]
    late = judged(silence=lambda prev: own_periods(prev, at=WATCHDOG_S + 0.0035))
    assert not late["checks"]["watchdog_in_time"]
    # The ECU that ramps only on frames: nothing in the silence, the ramp after it.
    on_frames = judged(silence=lambda prev: [])
    assert not on_frames["checks"]["watchdog_in_time"]
    held = judged(silence=lambda prev: own_periods(prev, hold=True))
    assert not held["checks"]["forces_as_specified"]
    slow = judged(silence=lambda prev: own_periods(prev, ramp_step=700))
    assert not slow["checks"]["forces_as_specified"]

    down = KINDS["iface-down-up"]  # its frames cannot leave: the first answer after up is 0
    assert run_judge(down, record_for(down, ecu_answers(down, out), periods))["passed"]
    ramp_after = run_judge(down, record_for(down, ecu_answers(down, out, silence=lambda p: []),
                                            periods))
    assert not ramp_after["checks"]["ramp_to_zero_in_20ms"]
    short = record_for(down, ecu_answers(down, out), periods)
    short.silence_s = WATCHDOG_S + 0.01  # down too briefly for the ramp to have run out
    assert not run_judge(down, short)["checks"]["ramp_to_zero_in_20ms"]


@pytest.mark.parametrize(("last_counter", "refused"), [
    (14, 0),  # 0 follows on: OK
    (12, 0),  # 2 lost, within MaxDeltaCounter (2, +1 by the check): OK_SOME_LOST
    (0, 1),   # REPEATED, then 1 follows on
    (5, 2),   # WRONG_SEQUENCE re-bases the counter, then SYNC (SyncCounterInit 1), then OK
])
def test_restart_refusals_follow_e2e_profile_1(last_counter, refused):
    rx = E2EReceiver(0x200)
    sender = E2ESender(0x200, counter=(last_counter - 3) % 15)
    for _ in range(4):
        assert rx.check(sender.protect(bytes(8))).accepted
    assert rx.last_valid_counter == last_counter
    assert restart_refusals(rx) == refused
    assert rx.last_valid_counter == last_counter, "the actuator's own state is left alone"
    assert restart_refusals(None) is None


def test_a_failsafe_before_the_fault_fails_the_kind():
    kind = KINDS["crc-single"]
    periods = ONSET + 30
    out, _ = stream(kind, periods)
    delivered = ecu_answers(kind, out)
    early = delivered[ONSET - 5]
    early.answer = toward_zero(delivered[ONSET - 6].answer, 750)  # a spurious ramp step
    result = run_judge(kind, record_for(kind, delivered, periods))
    assert result["measured"]["failsafe_before_onset"] == 1
    assert not result["checks"]["no_failsafe_before_onset"]
    assert not result["passed"]
