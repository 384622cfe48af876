#include "supervisor.h"

/* C99 compile-time checks (negative array size on failure) that the state machine covers the
 * DBC's names: every EcuMode value is one of its four modes, every FaultFlags bit is one
 * it raises, and the flags fit the uint8_t it keeps them in. A mode or fault kind added to the
 * DBC stops the build here until the supervisor handles it. */
typedef char sup_modes_are_the_dbc_modes[(PROTO_ECU_MODE_COUNT == 4u) ? 1 : -1];
typedef char sup_raises_every_dbc_fault[((SUP_FAULT_SENSOR_TIMEOUT | SUP_FAULT_CRC |
                                          SUP_FAULT_SEQUENCE | SUP_FAULT_RANGE | SUP_FAULT_OVERRUN |
                                          SUP_FAULT_REPEATED) == PROTO_FAULT_ALL)
                                            ? 1
                                            : -1];
typedef char sup_faults_fit_uint8[(PROTO_FAULT_ALL <= UINT8_MAX) ? 1 : -1];

static uint16_t add_sat16(uint16_t a, unsigned n)
{
    const unsigned sum = (unsigned)a + n;
    return (uint16_t)((sum > UINT16_MAX) ? UINT16_MAX : sum);
}

static unsigned popcount16(uint16_t v)
{
    unsigned n = 0;
    for (; v != 0u; v = (uint16_t)(v & (v - 1u))) {
        ++n;
    }
    return n;
}

static bool supervising(const supervisor_t *s)
{
    return s->mode == SUP_ACTIVE || s->mode == SUP_RECOVERY;
}

/* Enter (or stay in) FAILSAFE for the given cause; the error history restarts, so only the run of
 * good periods decides the way back. */
static void fail(supervisor_t *s, uint8_t cause)
{
    if (s->mode != SUP_FAILSAFE) {
        s->cause = 0;
    }
    s->mode = SUP_FAILSAFE;
    s->cause = (uint8_t)(s->cause | cause);
    s->events = (uint8_t)(s->events | cause);
    s->crc_history = 0;
    s->repeat_history = 0;
    s->good_run = 0;
    s->missing_run = 0;
}

void sup_init(supervisor_t *s, uint16_t recovery_periods)
{
    s->mode = SUP_INIT;
    s->cause = 0;
    s->events = 0;
    s->missing_run = 0;
    s->crc_history = 0;
    s->repeat_history = 0;
    s->good_run = 0;
    s->recovery_periods = (recovery_periods < SUP_RECOVERY_MIN_PERIODS)
                              ? (uint16_t)SUP_RECOVERY_MIN_PERIODS
                              : recovery_periods;
    s->rejected = 0;
    s->missed = 0;
    s->overruns = 0;
}

/* Shift one frame into a history; true when more than SUP_ERROR_LIMIT of the last
 * SUP_ERROR_WINDOW frames were errors. */
static bool record(uint16_t *history, bool error)
{
    *history = (uint16_t)((unsigned)*history << 1 | (error ? 1u : 0u));
    return popcount16(*history) > SUP_ERROR_LIMIT;
}

bool sup_on_frame(supervisor_t *s, e2e_status_t status, bool in_range)
{
    const bool crc_error = (status == E2E_WRONG_CRC);
    const bool repeated = (status == E2E_REPEATED);
    const bool sequence_error = (status == E2E_WRONG_SEQUENCE);
    const bool e2e_ok = e2e_status_usable(status);
    const bool accepted = e2e_ok && in_range;

    if (!accepted) {
        s->rejected = add_sat16(s->rejected, 1u);
    }
    uint8_t event = 0;
    event = (uint8_t)(event | (crc_error ? SUP_FAULT_CRC : 0u));
    event = (uint8_t)(event | (repeated ? SUP_FAULT_REPEATED : 0u));
    event = (uint8_t)(event | (sequence_error ? SUP_FAULT_SEQUENCE : 0u));
    event = (uint8_t)(event | ((e2e_ok && !in_range) ? SUP_FAULT_RANGE : 0u));
    s->events = (uint8_t)(s->events | event);

    if (!supervising(s)) {
        return accepted;
    }
    const bool too_many_crc = record(&s->crc_history, crc_error);
    const bool too_many_repeated = record(&s->repeat_history, repeated);
    if (sequence_error || (e2e_ok && !in_range)) {
        fail(s, event);
    } else if (too_many_crc) {
        fail(s, SUP_FAULT_CRC);
    } else if (too_many_repeated) {
        fail(s, SUP_FAULT_REPEATED);
    } else if (!accepted && s->mode == SUP_RECOVERY) {
        fail(s, event);
    }
    return accepted;
}

void sup_on_lost(supervisor_t *s, uint8_t n)
{
    if (s->mode == SUP_INIT || n == 0u) {
        return;
    }
    s->missed = add_sat16(s->missed, n);
    if (!supervising(s)) {
        return;
    }
    const unsigned run = (unsigned)s->missing_run + n;
    s->missing_run = (uint8_t)((run > SUP_MISSING_LIMIT) ? SUP_MISSING_LIMIT : run);
    if (s->missing_run >= SUP_MISSING_LIMIT || s->mode == SUP_RECOVERY) {
        fail(s, SUP_FAULT_SENSOR_TIMEOUT);
    }
}

void sup_on_silence(supervisor_t *s)
{
    if (supervising(s)) {
        fail(s, SUP_FAULT_SENSOR_TIMEOUT);
    }
}

void sup_on_overrun(supervisor_t *s)
{
    if (s->overruns < UINT8_MAX) {
        ++s->overruns;
    }
    s->events = (uint8_t)(s->events | SUP_FAULT_OVERRUN);
}

sup_action_t sup_on_period(supervisor_t *s, sup_period_t period)
{
    const bool fresh = (period == SUP_PERIOD_NEW_SAMPLE);
    if (period == SUP_PERIOD_NO_FRAME && s->mode != SUP_INIT) {
        s->missed = add_sat16(s->missed, 1u);
    }
    switch (s->mode) {
    case SUP_INIT:
        if (fresh) {
            s->mode = SUP_ACTIVE;
            return SUP_RUN_RESET;
        }
        return SUP_RAMP;
    case SUP_ACTIVE:
        if (fresh) {
            s->missing_run = 0;
            return SUP_RUN;
        }
        if (s->missing_run < SUP_MISSING_LIMIT) {
            ++s->missing_run;
        }
        if (s->missing_run >= SUP_MISSING_LIMIT) {
            fail(s, SUP_FAULT_SENSOR_TIMEOUT);
            return SUP_RAMP;
        }
        return SUP_RUN;
    case SUP_FAILSAFE:
        if (fresh) {
            s->mode = SUP_RECOVERY;
            s->good_run = 1;
        }
        return SUP_RAMP;
    case SUP_RECOVERY:
        if (!fresh) {
            fail(s, (period == SUP_PERIOD_NO_FRAME) ? SUP_FAULT_SENSOR_TIMEOUT : 0u);
            return SUP_RAMP;
        }
        s->good_run = add_sat16(s->good_run, 1u);
        if (s->good_run >= s->recovery_periods) {
            s->mode = SUP_ACTIVE;
            s->cause = 0;
            s->missing_run = 0;
            return SUP_RUN_RESET;
        }
        return SUP_RAMP;
    }
    return SUP_RAMP;
}

uint8_t sup_take_flags(supervisor_t *s)
{
    const uint8_t flags = (uint8_t)(s->cause | s->events);
    s->events = 0;
    return flags;
}
