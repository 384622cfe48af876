/* The supervisor's state machine, period by period (no clock involved: ecu.c supplies periods). */
#include "supervisor.h"
#include "testing.h"

static supervisor_t active(void)
{
    supervisor_t s;
    sup_init(&s, 50);
    CHECK(sup_on_frame(&s, E2E_INITIAL, true));
    CHECK_EQ(sup_on_period(&s, SUP_PERIOD_NEW_SAMPLE), SUP_RUN_RESET);
    CHECK_EQ(s.mode, SUP_ACTIVE);
    return s;
}

static void good_period(supervisor_t *s, sup_action_t expected)
{
    CHECK(sup_on_frame(s, E2E_OK, true));
    CHECK_EQ(sup_on_period(s, SUP_PERIOD_NEW_SAMPLE), expected);
}

static void bad_period(supervisor_t *s, e2e_status_t status)
{
    CHECK(!sup_on_frame(s, status, true));
    (void)sup_on_period(s, SUP_PERIOD_REJECTED);
}

static void test_init_waits_for_first_good_frame(void)
{
    supervisor_t s;
    sup_init(&s, 50);
    CHECK_EQ(s.mode, SUP_INIT);
    CHECK_EQ(sup_on_period(&s, SUP_PERIOD_NO_FRAME), SUP_RAMP);
    CHECK(!sup_on_frame(&s, E2E_WRONG_CRC, true));
    CHECK_EQ(sup_on_period(&s, SUP_PERIOD_REJECTED), SUP_RAMP);
    CHECK(!sup_on_frame(&s, E2E_INITIAL, false)); /* out of range: not a start */
    CHECK_EQ(sup_on_period(&s, SUP_PERIOD_REJECTED), SUP_RAMP);
    CHECK_EQ(s.mode, SUP_INIT);
    CHECK_EQ(s.rejected, 2);
    CHECK_EQ(s.missed, 0); /* silence before the first frame is not a loss */
    CHECK(sup_on_frame(&s, E2E_INITIAL, true));
    CHECK_EQ(sup_on_period(&s, SUP_PERIOD_NEW_SAMPLE), SUP_RUN_RESET);
    CHECK_EQ(s.mode, SUP_ACTIVE);
}

static void test_three_missing_periods_fail(void)
{
    supervisor_t s = active();
    CHECK_EQ(sup_on_period(&s, SUP_PERIOD_NO_FRAME), SUP_RUN);
    bad_period(&s, E2E_WRONG_CRC);
    CHECK_EQ(s.mode, SUP_ACTIVE);
    good_period(&s, SUP_RUN); /* the run restarts */
    CHECK_EQ(sup_on_period(&s, SUP_PERIOD_NO_FRAME), SUP_RUN);
    CHECK_EQ(sup_on_period(&s, SUP_PERIOD_NO_FRAME), SUP_RUN);
    CHECK_EQ(sup_on_period(&s, SUP_PERIOD_NO_FRAME), SUP_RAMP);
    CHECK_EQ(s.mode, SUP_FAILSAFE);
    CHECK_EQ(s.cause, SUP_FAULT_SENSOR_TIMEOUT);
    CHECK_EQ(s.missed, 4);
}

static void test_counter_gaps_count_as_missing(void)
{
    supervisor_t s = active();
    sup_on_lost(&s, 2);
    good_period(&s, SUP_RUN);
    CHECK_EQ(s.missed, 2);
    CHECK_EQ(sup_on_period(&s, SUP_PERIOD_NO_FRAME), SUP_RUN);
    sup_on_lost(&s, 2); /* 1 + 2 consecutive */
    CHECK_EQ(s.mode, SUP_FAILSAFE);
    CHECK_EQ(s.cause, SUP_FAULT_SENSOR_TIMEOUT);
}

static void test_crc_errors_beyond_limit_fail(void)
{
    supervisor_t s = active();
    for (unsigned k = 0; k < 3u; ++k) { /* 3 in the window: tolerated */
        bad_period(&s, E2E_WRONG_CRC);
        for (unsigned g = 0; g < 4u; ++g) {
            good_period(&s, SUP_RUN);
        }
    }
    for (unsigned g = 0; g < 2u; ++g) {
        good_period(&s, SUP_RUN); /* the first error is now 17 frames back */
    }
    bad_period(&s, E2E_WRONG_CRC);
    CHECK_EQ(s.mode, SUP_ACTIVE);
    good_period(&s, SUP_RUN);
    bad_period(&s, E2E_WRONG_CRC); /* 4 in the last 16 */
    CHECK_EQ(s.mode, SUP_FAILSAFE);
    CHECK_EQ(s.cause, SUP_FAULT_CRC);
    CHECK_EQ(sup_take_flags(&s), SUP_FAULT_CRC);
}

static void test_repeated_frames_beyond_limit_fail(void)
{
    supervisor_t s = active();
    for (unsigned k = 0; k < 4u; ++k) {
        CHECK_EQ(s.mode, SUP_ACTIVE);
        bad_period(&s, E2E_REPEATED);
        good_period(&s, (k < 3u) ? SUP_RUN : SUP_RAMP);
    }
    CHECK_EQ(s.mode, SUP_RECOVERY);
    CHECK_EQ(s.cause, SUP_FAULT_REPEATED);
    CHECK_EQ(s.rejected, 4);
}

static void test_sequence_and_range_errors_fail_at_once(void)
{
    supervisor_t s = active();
    CHECK(!sup_on_frame(&s, E2E_WRONG_SEQUENCE, true));
    CHECK_EQ(s.mode, SUP_FAILSAFE);
    CHECK_EQ(s.cause, SUP_FAULT_SEQUENCE);
    s = active();
    CHECK(!sup_on_frame(&s, E2E_OK, false));
    CHECK_EQ(s.mode, SUP_FAILSAFE);
    CHECK_EQ(s.cause, SUP_FAULT_RANGE);
    CHECK_EQ(sup_on_period(&s, SUP_PERIOD_REJECTED), SUP_RAMP);
}

static void test_recovery_needs_a_full_run(void)
{
    supervisor_t s = active();
    sup_on_silence(&s);
    CHECK_EQ(s.mode, SUP_FAILSAFE);
    good_period(&s, SUP_RAMP);
    CHECK_EQ(s.mode, SUP_RECOVERY);
    CHECK_EQ(sup_take_flags(&s), SUP_FAULT_SENSOR_TIMEOUT);
    CHECK_EQ(sup_take_flags(&s), SUP_FAULT_SENSOR_TIMEOUT); /* the cause stays until ACTIVE */
    for (unsigned k = 2; k < 50u; ++k) {
        good_period(&s, SUP_RAMP);
    }
    CHECK_EQ(s.mode, SUP_RECOVERY);
    bad_period(&s, E2E_WRONG_CRC); /* one bad frame: start again */
    CHECK_EQ(s.mode, SUP_FAILSAFE);
    for (unsigned k = 1; k < 50u; ++k) {
        good_period(&s, SUP_RAMP);
    }
    good_period(&s, SUP_RUN_RESET); /* the 50th good period */
    CHECK_EQ(s.mode, SUP_ACTIVE);
    CHECK_EQ(sup_take_flags(&s), SUP_FAULT_CRC); /* the event remains reported once */
    CHECK_EQ(sup_take_flags(&s), 0);
}

static void test_recovery_interrupted_by_silence(void)
{
    supervisor_t s = active();
    sup_on_silence(&s);
    good_period(&s, SUP_RAMP);
    CHECK_EQ(sup_on_period(&s, SUP_PERIOD_NO_FRAME), SUP_RAMP);
    CHECK_EQ(s.mode, SUP_FAILSAFE);
    good_period(&s, SUP_RAMP);
    sup_on_lost(&s, 1);
    CHECK_EQ(s.mode, SUP_FAILSAFE);
}

/* Periodic mode: a bad frame and a good one in the same period still restart the run. */
static void test_recovery_restarts_on_a_bad_frame_within_a_period(void)
{
    supervisor_t s = active();
    sup_on_silence(&s);
    good_period(&s, SUP_RAMP);
    good_period(&s, SUP_RAMP);
    CHECK_EQ(s.good_run, 2);
    CHECK(!sup_on_frame(&s, E2E_REPEATED, true));
    CHECK(sup_on_frame(&s, E2E_OK, true));
    CHECK_EQ(sup_on_period(&s, SUP_PERIOD_NEW_SAMPLE), SUP_RAMP);
    CHECK_EQ(s.mode, SUP_RECOVERY);
    CHECK_EQ(s.good_run, 1);
    CHECK_EQ(s.cause, SUP_FAULT_REPEATED);
}

static void test_minimum_recovery_run(void)
{
    supervisor_t s;
    sup_init(&s, 3);
    CHECK_EQ(s.recovery_periods, SUP_RECOVERY_MIN_PERIODS);
    sup_init(&s, 400);
    CHECK_EQ(s.recovery_periods, 400);
}

static void test_counters_saturate(void)
{
    supervisor_t s = active();
    for (unsigned k = 0; k < 70000u; ++k) {
        (void)sup_on_frame(&s, E2E_WRONG_CRC, true);
        (void)sup_on_period(&s, SUP_PERIOD_NO_FRAME);
        sup_on_overrun(&s);
    }
    CHECK_EQ(s.rejected, UINT16_MAX);
    CHECK_EQ(s.missed, UINT16_MAX);
    CHECK_EQ(s.overruns, UINT8_MAX);
    CHECK_EQ(sup_take_flags(&s) & (SUP_FAULT_CRC | SUP_FAULT_OVERRUN),
             SUP_FAULT_CRC | SUP_FAULT_OVERRUN);
}

void run_supervisor_tests(void)
{
    RUN(test_init_waits_for_first_good_frame);
    RUN(test_three_missing_periods_fail);
    RUN(test_counter_gaps_count_as_missing);
    RUN(test_crc_errors_beyond_limit_fail);
    RUN(test_repeated_frames_beyond_limit_fail);
    RUN(test_sequence_and_range_errors_fail_at_once);
    RUN(test_recovery_needs_a_full_run);
    RUN(test_recovery_interrupted_by_silence);
    RUN(test_recovery_restarts_on_a_bad_frame_within_a_period);
    RUN(test_minimum_recovery_run);
    RUN(test_counters_saturate);
}
