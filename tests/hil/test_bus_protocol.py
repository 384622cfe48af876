"""The firmware's protocol over the real bus: every fault shows in EcuStatus, the force ramps to
zero within 20 periods, and the ECU recovers (in the VM under `make test-hil`).

The firmware's rules (firmware/core/supervisor.h): more than 3 wrong-CRC or repeated frames in the
last 16, any wrong-sequence frame (counter jump > 3), any out-of-range signal and bus silence put
it in FAILSAFE; the force then ramps to zero within ECU_FAILSAFE_RAMP_US = 20 ms; the first good
frame starts RECOVERY, and 50 good periods bring it back to ACTIVE. A small gap (1..2 frames) is
only counted in MissedFrames. Each fault is placed so that the frame that trips FAILSAFE is the
10th of a block, the one an EcuStatus follows, so the status shows FAILSAFE itself.
"""

from __future__ import annotations

import time

import pytest

from hil.can.link import firmware_link

DEFL_M, ACC_M_S2 = 0.02, 3.0  # a steady reading the controller answers with a clear force
RAMP_PERIODS = 20             # ECU_FAILSAFE_RAMP_US / T
RECOVERY_PERIODS = 50         # SUP_RECOVERY_MIN_PERIODS
SILENCE_TIMEOUT_MS = 400  # well above the bench's own pauses in a busy emulated VM
BACKLOG_TIMEOUT_S = 30.0  # reading a silence's queued frames (about 800) in the slowest VM
FAULT_BITS = {"sensor_timeout": 0x01, "crc_errors": 0x02, "sequence_errors": 0x04,
              "signal_out_of_range": 0x08, "repeated_frames": 0x20}
# Loop overruns (bit 4) are the ECU's own timing: a step longer than T, which an emulated CPU
# shared with other work produces now and then. They are reported, never a fault, so the checks
# of "no fault" below leave that bit out.
OVERRUN = 0x10


def faults(status) -> int:
    """FaultFlags without the overrun bit."""
    return status.fault_flags & ~OVERRUN


class Driver:
    """Sends good or hand-made sensor frames through a FirmwareLink; keeps every answered force
    (raw) and every EcuStatus with the number of answers seen when it arrived."""

    def __init__(self, link):
        self.link = link
        self.forces: list[int] = []
        self.statuses: list[tuple[int, object]] = []
        self.last_good: tuple[bytes, int] | None = None
        self.own: list[int] = []  # ForceCmds of the ECU's own periods in a silence

    def _note_status(self) -> None:
        status = self.link.last_status
        if status is not None and (not self.statuses or self.statuses[-1][1] is not status):
            self.statuses.append((len(self.forces), status))

    def send(self, payload: bytes, echo: int, timeout_s: float = 2.0) -> None:
        _, reply = self.link.exchange(payload, echo=echo, timeout_s=timeout_s)
        assert reply is not None, "the ECU answers every sensor frame, good or bad"
        self.forces.append(reply.force_raw)
        self._note_status()

    def next_frame(self, defl=DEFL_M, acc=ACC_M_S2, strict=True) -> tuple[bytes, int]:
        echo = self.link.sender.counter
        return self.link.sender.protect(self.link.encode_sensor(defl, acc, strict=strict)), echo

    def good(self, n: int, timeout_s: float = 2.0) -> None:
        for _ in range(n):
            self.send(*self.next_frame(), timeout_s)

    def align(self, frames_to_come: int) -> None:
        """Good frames until the ``frames_to_come``-th next frame ends a 10-frame status block."""
        self.good(-(self.link.frames()["sent"] + frames_to_come) % 10)

    def settle(self) -> None:
        """Take the EcuStatus that follows the last answer (if any)."""
        self.link.receive(0.2)
        self._note_status()


def bad_crc(d: Driver) -> None:
    payload, echo = d.next_frame()
    d.send(bytes([payload[0] ^ 0x5A]) + payload[1:], echo)


def repeat_last(d: Driver) -> None:
    d.send(*d.last_good)


def good_kept(d: Driver) -> None:
    d.last_good = d.next_frame()
    d.send(*d.last_good)


def inject_crc(d: Driver) -> int:
    """bad, good, bad, good, bad, good, bad: the 4th wrong CRC in 16 frames trips FAILSAFE."""
    d.align(7)
    for i in range(7):
        (good_kept if i % 2 else bad_crc)(d)
    return 4


def inject_repeated(d: Driver) -> int:
    """good, then (repeat, good) x3 and a repeat: the 4th repeated frame trips FAILSAFE."""
    d.align(8)
    good_kept(d)
    for i in range(7):
        (good_kept if i % 2 else repeat_last)(d)
    return 4


def inject_gap(d: Driver) -> int:
    """The counter jumps by 6 (5 frames missing): WRONG_SEQUENCE."""
    d.align(1)
    d.link.sender.counter = (d.link.sender.counter + 5) % 15
    d.send(*d.next_frame())
    return 1


def inject_out_of_range(d: Driver) -> int:
    """SuspDefl 0.2 m, outside the DBC range +-0.1 m (the raw value still fits its 16 bits)."""
    d.align(1)
    d.send(*d.next_frame(defl=0.2, strict=False))
    return 1


def inject_silence(d: Driver) -> int:
    """No frame for the silence timeout and 0.3 s more: the watchdog reports at once, without a
    frame, and the ECU ramps the force on its own periods (ForceCmds that answer no frame)."""
    end = time.monotonic() + SILENCE_TIMEOUT_MS / 1000 + 0.3
    while (left := end - time.monotonic()) > 0:
        reply = d.link.receive(min(left, 0.05))
        if reply is not None:
            d.own.append(reply.force_raw)
    return 0


FAULTS = {
    "crc": (inject_crc, "crc_errors"),
    "repeated": (inject_repeated, "repeated_frames"),
    "gap": (inject_gap, "sequence_errors"),
    "out_of_range": (inject_out_of_range, "signal_out_of_range"),
    "silence": (inject_silence, "sensor_timeout"),
}


@pytest.mark.bus
@pytest.mark.parametrize("fault", list(FAULTS))
def test_fault_failsafe_ramp_and_recovery(fault, can_iface, ecu_binary, tmp_path, vehicle):
    inject, flag = FAULTS[fault]
    with firmware_link(can_iface, log_path=tmp_path / "bus.log", period_s=vehicle.dt,
                       binary=ecu_binary,
                       ecu_timeout_ms=SILENCE_TIMEOUT_MS if fault == "silence" else None) as link:
        d = Driver(link)
        d.good(60)
        assert d.statuses[-1][1].mode == "ACTIVE" and faults(d.statuses[-1][1]) == 0
        assert d.forces[-1] != 0, "the controller must push for the ramp to show"
        rejected_before = d.statuses[-1][1].rejected_frames
        rejected = inject(d)
        d.settle()
        trip = len(d.forces) - 1 if fault != "silence" else len(d.forces)  # first ramped answer
        failsafe = d.statuses[-1][1]
        # After a silence the ECU's own periods (one ForceCmd per T) are still queued in front of
        # the answer to the first frame back: a slow VM reads them slower than the ECU wrote them.
        d.good(1, BACKLOG_TIMEOUT_S if fault == "silence" else 2.0)
        d.good(RECOVERY_PERIODS + 29)
        forces = d.forces

    assert failsafe.mode == "FAILSAFE", failsafe
    assert failsafe.fault_flags & FAULT_BITS[flag], failsafe
    assert failsafe.rejected_frames - rejected_before == rejected

    if fault == "silence":  # the ECU ramped on its own periods, one ForceCmd each, within 20
        own = [abs(f) for f in d.own]
        assert own[0] < abs(forces[trip - 1]) and own == sorted(own, reverse=True), own[:25]
        # ... reached 0 within 20 of them (fewer when a busy VM ticks late: the ramp is 20 ms of
        # the ECU's clock) and kept answering its own periods at zero for the 0.3 s after it
        assert 0 in own[:RAMP_PERIODS] and len(own) > own.index(0) + 5, own[:25]
    # The ramp: |force| never grows and reaches 0 within 20 periods of the fault ...
    ramp = [abs(f) for f in forces[trip:trip + RAMP_PERIODS]]
    assert ramp == sorted(ramp, reverse=True) and ramp[-1] == 0, forces[trip - 2:trip + 22]
    assert ramp[0] < abs(forces[trip - 1]) or forces[trip - 1] == 0
    # ... and stays 0 until RECOVERY has seen 50 good periods, then the controller acts again.
    back = next(i for i in range(trip + RAMP_PERIODS, len(forces)) if forces[i] != 0)
    assert trip + RECOVERY_PERIODS - 1 <= back <= trip + RECOVERY_PERIODS + 1, (trip, back)
    after = [s for at, s in d.statuses if at > trip + 1]
    if fault == "silence":
        # EcuStatus frames of the ECU's own silent periods can still be queued when the bench
        # resumes (a slow VM lags the ECU's 1 kHz); they say FAILSAFE and come before any status
        # of the resumed run.
        while after and after[0].mode == "FAILSAFE":
            after.pop(0)
    modes = [s.mode for s in after]
    assert modes[0] == "RECOVERY" and modes[-1] == "ACTIVE", modes
    # never back: RECOVERY, then ACTIVE
    assert set(modes) <= {"RECOVERY", "ACTIVE"}, modes
    assert modes == sorted(modes, key=["RECOVERY", "ACTIVE"].index), modes
    assert all(s.fault_flags & FAULT_BITS[flag] for s in after if s.mode == "RECOVERY")
    assert faults(after[-1]) == 0
    assert link.frames()["lost"] == 0 and link.frames()["e2e_errors"] == 0


@pytest.mark.bus
def test_small_gap_is_counted_not_a_fault(can_iface, ecu_binary, tmp_path, vehicle):
    with firmware_link(can_iface, log_path=tmp_path / "bus.log", period_s=vehicle.dt,
                       binary=ecu_binary) as link:
        d = Driver(link)
        d.good(30)
        missed_before = d.statuses[-1][1].missed_frames
        d.align(1)
        link.sender.counter = (link.sender.counter + 2) % 15  # 2 frames never sent
        d.send(*d.next_frame())
        d.settle()
        status = d.statuses[-1][1]
    assert status.mode == "ACTIVE" and faults(status) == 0
    assert status.missed_frames - missed_before == 2
    assert all(f != 0 for f in d.forces[-5:])
