/* The ECU end to end on the mock HAL: frames in, frames out, both run modes, every fail-safe path,
 * and random input that must never produce a force beyond Fmax. */
#include <string.h>

#include "controller_tables.h"
#include "ecu.h"
#include "frames.h"
#include "mock_hal.h"
#include "testing.h"

#define PERIOD_US  1000u
#define TIMEOUT_US 200000u
#define FMAX       15000

/* u = x + 2 defl, x' = rshr(x + 2 defl, 1): a first-order lag, so a state reset is visible. */
static const int32_t integrator_out[3] = {1, 2, 0};
static const int32_t integrator_rows[4] = {1, 2, 0, 0};
static const uint8_t integrator_shift[1] = {1};
static const ctrl_tables_t integrator = {
    1, 2, integrator_out, 0, integrator_rows, integrator_shift, FMAX};

static ecu_t ecu;
static ecu_run_mode_t mode_under_test;

static void start(const ctrl_tables_t *tables, ecu_run_mode_t mode)
{
    mock_hal_reset();
    mode_under_test = mode;
    const ecu_config_t config = {mode, PERIOD_US, TIMEOUT_US};
    CHECK(ecu_init(&ecu, tables, &config));
}

/* One step with one frame (triggered: the frame itself; periodic: the frame queued, then one
 * tick); returns the single ForceCmd it must send (and checks its E2E). */
static force_cmd_t step_frame(const hal_can_frame_t *frame)
{
    mock_tx_clear();
    if (mode_under_test == ECU_TRIGGERED) {
        ecu_on_frame(&ecu, frame);
    } else {
        CHECK(mock_rx_push(frame));
        mock_advance(PERIOD_US);
        ecu_on_tick(&ecu);
    }
    force_cmd_t cmd = {false, 0, 0, 0};
    CHECK(mock_tx_count() >= 1u);
    CHECK(decode_force(mock_tx(0), &cmd));
    CHECK(cmd.crc_ok);
    return cmd;
}

static force_cmd_t step(uint8_t counter, int16_t defl, int16_t acc)
{
    const hal_can_frame_t f = sensor_frame(counter, defl, acc);
    return step_frame(&f);
}

/* The last EcuStatus sent in this step, if any. */
static bool last_status(ecu_status_t *status)
{
    for (size_t i = mock_tx_count(); i-- > 0u;) {
        if (decode_status(mock_tx(i), status)) {
            CHECK(status->crc_ok);
            return true;
        }
    }
    return false;
}

static void test_every_frame_answered_with_the_controller_force(void)
{
    start(&ctrl_tables, ECU_TRIGGERED);
    ctrl_state_t shadow;
    ctrl_reset(&shadow);
    for (unsigned k = 0; k < 300u; ++k) {
        const int16_t defl = (int16_t)((int)(k * 37u % 4001u) - 2000);
        const int16_t acc = (int16_t)((int)(k * 91u % 6001u) - 3000);
        const force_cmd_t cmd = step((uint8_t)(k % 15u), defl, acc);
        const int32_t y[2] = {defl, acc};
        CHECK_EQ(cmd.force, ctrl_step(&shadow, &ctrl_tables, y));
        CHECK_EQ(cmd.echo, k % 15u);
        CHECK_EQ(cmd.counter, k % 15u);
        ecu_status_t status;
        const bool has_status = last_status(&status);
        CHECK_EQ(has_status, (k + 1u) % 10u == 0u);
        CHECK_EQ(mock_tx_count(), has_status ? 2u : 1u);
        if (has_status) {
            CHECK_EQ(status.mode, SUP_ACTIVE);
            CHECK_EQ(status.flags, 0);
            CHECK_EQ(status.counter, ((k + 1u) / 10u - 1u) % 15u);
        }
    }
}

/* Drive the integrator to +Fmax, then fail with the given frame: the force must fall to zero
 * within 20 ms (20 periods) and never rise. */
static void check_ramp_after(ecu_run_mode_t mode, const hal_can_frame_t *fault,
                             uint8_t expected_cause)
{
    start(&integrator, mode);
    uint8_t counter = 0;
    for (; counter < 5u; ++counter) {
        (void)step(counter, 7000, 0);
    }
    CHECK_EQ(step(counter++, 7000, 0).force, FMAX);
    int32_t previous = FMAX;
    const force_cmd_t first = step_frame(fault);
    CHECK(first.force < previous);
    CHECK_EQ(ecu.sup.mode, SUP_FAILSAFE);
    CHECK_EQ(ecu.sup.cause & expected_cause, expected_cause);
    previous = first.force;
    unsigned periods = 1;
    while (previous != 0 && periods < 100u) {
        const int32_t force = step((uint8_t)(counter++ % 15u), 7000, 0).force;
        CHECK(force >= 0 && force <= previous);
        previous = force;
        ++periods;
    }
    CHECK_EQ(previous, 0);
    CHECK(periods * PERIOD_US <= ECU_FAILSAFE_RAMP_US);
    testing_note("%s, cause 0x%02x: force from Fmax to 0 in %u periods",
                 mode == ECU_TRIGGERED ? "triggered" : "periodic", expected_cause, periods);
}

static void test_failsafe_ramps_to_zero_within_20ms(void)
{
    const hal_can_frame_t out_of_range = sensor_frame(6, 7000, 20001); /* BodyAcc > 40 m/s^2 */
    const hal_can_frame_t jump = sensor_frame(13, 7000, 0);            /* counter jump of 7 */
    const ecu_run_mode_t modes[2] = {ECU_TRIGGERED, ECU_PERIODIC};
    for (unsigned m = 0; m < 2u; ++m) {
        check_ramp_after(modes[m], &out_of_range, SUP_FAULT_RANGE);
        check_ramp_after(modes[m], &jump, SUP_FAULT_SEQUENCE);
    }
}

static void test_recovery_resets_the_controller(void)
{
    start(&integrator, ECU_TRIGGERED);
    for (uint8_t c = 0; c < 10u; ++c) {
        (void)step(c, 1000, 0);
    }
    CHECK(ecu.ctrl.x[0] > 900);
    hal_can_frame_t bad = sensor_frame(10, 1000, 0);
    bad.data[3] ^= 0x40u;
    for (unsigned k = 0; k < 3u; ++k) {
        (void)step_frame(&bad); /* the same corrupted frame: wrong CRC three times running */
    }
    CHECK_EQ(ecu.sup.mode, SUP_FAILSAFE);
    unsigned k = 0;
    for (; ecu.sup.mode != SUP_ACTIVE && k < 200u; ++k) {
        const force_cmd_t cmd = step((uint8_t)((k + 3u) % 15u), 1000, 0);
        if (ecu.sup.mode != SUP_ACTIVE) {
            CHECK(cmd.force <= FMAX);
        } else {
            CHECK_EQ(cmd.force, 2000); /* x = 0 again: u = 2 * defl */
        }
    }
    CHECK_EQ(k, 50u); /* first frame after the fault is INITIAL, then 49 more */
    hal_can_frame_t other = sensor_frame(0, 1000, 0);
    other.id = 0x101u;
    mock_tx_clear();
    ecu_on_frame(&ecu, &other);
    CHECK_EQ(mock_tx_count(), 0u); /* other identifiers are ignored: no step, no answer */
}

static void test_crc_error_is_answered_with_held_sample(void)
{
    start(&integrator, ECU_TRIGGERED);
    (void)step(0, 100, 0); /* u = 200, x = 100 */
    hal_can_frame_t bad = sensor_frame(1, 5000, 0);
    bad.data[0] ^= 0xFFu;
    const force_cmd_t cmd = step_frame(&bad);
    CHECK_EQ(cmd.echo, 1);
    CHECK_EQ(cmd.force, 300); /* x + 2 * 100: the held sample, not 5000 */
    CHECK_EQ(ecu.sup.mode, SUP_ACTIVE);
    CHECK_EQ(ecu.sup.rejected, 1);
}

/* Frames that arrived corrupted are rejected steps, not also lost ones: two in a row are two
 * missing periods, below the limit of three. */
static void test_corrupted_frames_are_not_counted_as_lost(void)
{
    start(&integrator, ECU_TRIGGERED);
    (void)step(0, 100, 0);
    for (uint8_t c = 1; c <= 2u; ++c) {
        hal_can_frame_t bad = sensor_frame(c, 100, 0);
        bad.data[2] ^= 0x01u;
        (void)step_frame(&bad);
    }
    (void)step(3, 100, 0);
    CHECK_EQ(ecu.sup.mode, SUP_ACTIVE);
    CHECK_EQ(ecu.sup.rejected, 2);
    CHECK_EQ(ecu.sup.missed, 0);
    (void)step(6, 100, 0); /* 4 and 5 never arrived */
    CHECK_EQ(ecu.sup.missed, 2);
    CHECK_EQ(ecu.sup.mode, SUP_ACTIVE);
    (void)step(6, 100, 0);
    (void)step(9, 100, 0);                /* 6 repeated, 7 and 8 lost: 3 periods without a sample */
    CHECK_EQ(ecu.sup.mode, SUP_RECOVERY); /* failed on the gap; frame 9 starts the way back */
    CHECK_EQ(ecu.sup.cause, SUP_FAULT_SENSOR_TIMEOUT);
}

/* The ForceCmds and EcuStatus frames sent since the last mock_tx_clear(). */
static void sent_frames(force_cmd_t *forces, size_t *n_forces, ecu_status_t *status,
                        size_t *n_status)
{
    *n_forces = 0;
    *n_status = 0;
    for (size_t i = 0; i < mock_tx_count(); ++i) {
        force_cmd_t cmd;
        if (decode_force(mock_tx(i), &cmd)) {
            CHECK(cmd.crc_ok);
            forces[(*n_forces)++] = cmd;
        } else {
            CHECK(decode_status(mock_tx(i), status));
            CHECK(status->crc_ok);
            ++*n_status;
        }
    }
}

/* Triggered mode: bus silence longer than the timeout puts the ECU in FAILSAFE with an EcuStatus
 * at once, and it then runs the periods itself: one ramped ForceCmd per period (echoing the last
 * frame), zero within 20 ms; nothing at all before the timeout, however often the port asks. */
static void test_silence_ramps_on_the_ecus_own_timer(void)
{
    start(&integrator, ECU_TRIGGERED);
    uint8_t counter = 0;
    for (; counter < 6u; ++counter) {
        (void)step(counter, 7000, 0);
    }
    CHECK_EQ(step(counter, 7000, 0).force, FMAX);
    mock_tx_clear();
    CHECK_EQ(ecu_idle_due_us(&ecu), TIMEOUT_US + 1u);
    for (uint32_t t = 997u; t < TIMEOUT_US; t += 997u) { /* a lock-step pause: no output */
        mock_advance(997u);
        ecu_on_idle(&ecu);
    }
    mock_set_time(TIMEOUT_US);
    ecu_on_idle(&ecu);
    CHECK_EQ(mock_tx_count(), 0u);
    CHECK_EQ(ecu_idle_due_us(&ecu), 1u);
    mock_advance(1);
    ecu_on_idle(&ecu);
    force_cmd_t forces[64];
    size_t n_forces = 0;
    size_t n_status = 0;
    ecu_status_t status;
    sent_frames(forces, &n_forces, &status, &n_status);
    CHECK_EQ(n_status, 1u); /* at once, before the first ramped ForceCmd */
    CHECK(decode_status(mock_tx(0), &status));
    CHECK_EQ(status.mode, SUP_FAILSAFE);
    CHECK_EQ(status.flags & SUP_FAULT_SENSOR_TIMEOUT, SUP_FAULT_SENSOR_TIMEOUT);
    CHECK_EQ(n_forces, 1u);
    CHECK_EQ(forces[0].force, FMAX - FMAX / 20);
    CHECK_EQ(forces[0].echo, counter);
    CHECK_EQ(ecu_idle_due_us(&ecu), PERIOD_US);
    /* once per period, however often the port calls: ramp to 0 within 20 periods, then 0 */
    unsigned periods = 1;
    int32_t previous = forces[0].force;
    mock_tx_clear();
    for (unsigned call = 0; call < 4u * 30u; ++call) {
        mock_advance(PERIOD_US / 4u);
        ecu_on_idle(&ecu);
    }
    sent_frames(forces, &n_forces, &status, &n_status);
    CHECK_EQ(n_forces, 30u);
    CHECK_EQ(n_status, 3u);
    CHECK_EQ(status.mode, SUP_FAILSAFE);
    for (size_t i = 0; i < n_forces; ++i) {
        CHECK(forces[i].force >= 0 && forces[i].force <= previous);
        CHECK_EQ(forces[i].echo, counter);
        periods += (previous != 0) ? 1u : 0u;
        previous = forces[i].force;
    }
    CHECK_EQ(previous, 0);
    CHECK(periods * PERIOD_US <= ECU_FAILSAFE_RAMP_US);
    CHECK_EQ(ecu.sup.missed, 31u); /* every own period is a period without a frame */
    testing_note("silence: FAILSAFE status at the timeout, force from Fmax to 0 in %u periods",
                 periods);
    /* frames again: the receiver re-synchronised (INITIAL), RECOVERY, no more own periods */
    (void)step((uint8_t)((counter + 9u) % 15u), 7000, 0);
    CHECK_EQ(ecu.sup.mode, SUP_RECOVERY);
    CHECK_EQ(ecu.sup.missed, 31u); /* INITIAL: no counter gap to count */
    mock_tx_clear();
    mock_advance(PERIOD_US * 5u);
    ecu_on_idle(&ecu);
    CHECK_EQ(mock_tx_count(), 0u);
}

/* A port that calls late runs one period per call (the ramp's steps are not bunched), and one
 * more than the ramp's length behind skips to now; before the first frame (INIT) and in
 * periodic mode the watchdog has nothing to do. */
static void test_silence_timer_edges(void)
{
    start(&integrator, ECU_TRIGGERED);
    CHECK_EQ(ecu_idle_due_us(&ecu), UINT32_MAX);
    mock_advance(10u * TIMEOUT_US);
    ecu_on_idle(&ecu);
    CHECK_EQ(mock_tx_count(), 0u); /* INIT: silent until the first frame */
    (void)step(0, 7000, 0);
    mock_advance(TIMEOUT_US + 1u);
    ecu_on_idle(&ecu); /* FAILSAFE: status and the first own period */
    mock_advance(5u * PERIOD_US);
    mock_tx_clear();
    ecu_on_idle(&ecu);
    CHECK_EQ(mock_tx_count(), 1u);       /* one period per call ... */
    CHECK_EQ(ecu_idle_due_us(&ecu), 0u); /* ... and the next ones are due at once */
    mock_advance(30u * PERIOD_US);
    ecu_on_idle(&ecu);
    CHECK_EQ(ecu_idle_due_us(&ecu), PERIOD_US); /* far behind: skipped to now */
    start(&integrator, ECU_PERIODIC);
    CHECK_EQ(ecu_idle_due_us(&ecu), UINT32_MAX);
}

static void test_periodic_mode(void)
{
    start(&integrator, ECU_PERIODIC);
    mock_tx_clear();
    ecu_on_tick(&ecu); /* INIT, nothing received: force 0, no loss counted */
    force_cmd_t cmd;
    CHECK(decode_force(mock_tx(0), &cmd));
    CHECK_EQ(cmd.force, 0);
    CHECK_EQ(ecu.sup.missed, 0);

    const hal_can_frame_t a = sensor_frame(0, 100, 0), b = sensor_frame(1, 300, 0);
    CHECK(mock_rx_push(&a));
    CHECK(mock_rx_push(&b));
    mock_tx_clear();
    mock_advance(PERIOD_US);
    ecu_on_tick(&ecu);
    CHECK_EQ(mock_tx_count(), 1u);
    CHECK(decode_force(mock_tx(0), &cmd));
    CHECK_EQ(cmd.echo, 1);
    CHECK_EQ(cmd.force, 600); /* the newest sample only */
    for (unsigned k = 0; k < 2u; ++k) {
        mock_advance(PERIOD_US);
        ecu_on_tick(&ecu);
        CHECK_EQ(ecu.sup.mode, SUP_ACTIVE);
    }
    mock_advance(PERIOD_US);
    ecu_on_tick(&ecu); /* third empty period */
    CHECK_EQ(ecu.sup.mode, SUP_FAILSAFE);
    CHECK_EQ(ecu.sup.missed, 3);
    const hal_can_frame_t c = sensor_frame(5, 300, 0); /* gap of 3: not counted twice */
    CHECK(mock_rx_push(&c));
    mock_advance(PERIOD_US);
    ecu_on_tick(&ecu);
    CHECK_EQ(ecu.sup.missed, 3);
    CHECK_EQ(ecu.sup.mode, SUP_RECOVERY);
    CHECK_EQ(ecu.sup.overruns, 0);
    mock_advance(3u * PERIOD_US); /* a late tick */
    ecu_on_tick(&ecu);
    CHECK_EQ(ecu.sup.overruns, 1);
}

/* A step longer than T is an overrun in periodic mode only: in triggered (lock-step) mode the
 * sender sets the pace, and the wall-clock step time says nothing about the loop. */
static void test_slow_step_is_an_overrun_in_periodic_mode_only(void)
{
    start(&integrator, ECU_PERIODIC);
    mock_set_time_per_call(PERIOD_US + 1u);
    (void)step(0, 100, 0);
    CHECK(ecu.sup.overruns >= 1u);
    CHECK(ecu.steps == 1u);
    start(&integrator, ECU_TRIGGERED);
    mock_set_time_per_call(PERIOD_US + 1u);
    for (uint8_t k = 0; k < 30u; ++k) {
        (void)step((uint8_t)(k % 15u), 100, 0);
    }
    mock_set_time_per_call(0);
    CHECK_EQ(ecu.sup.overruns, 0);
    CHECK_EQ(ecu.sup.mode, SUP_ACTIVE);
    ecu_status_t status;
    CHECK(last_status(&status));
    CHECK_EQ(status.overruns, 0);
    CHECK_EQ(status.flags & SUP_FAULT_OVERRUN, 0);
}

static void test_refused_sends_are_counted(void)
{
    start(&integrator, ECU_TRIGGERED);
    mock_set_tx_refuse(true);
    const hal_can_frame_t f = sensor_frame(1, 100, 0);
    for (unsigned k = 0; k < 10u; ++k) {
        ecu_on_frame(&ecu, &f);
    }
    CHECK_EQ(ecu.tx_failures, 11u); /* 10 ForceCmd + the 10th step's EcuStatus */
    mock_set_tx_refuse(false);
}

static void test_invalid_setup_is_refused(void)
{
    mock_hal_reset();
    ecu_config_t config = {ECU_TRIGGERED, PERIOD_US, TIMEOUT_US};
    CHECK(ecu_init(&ecu, &integrator, &config));
    config.period_us = 0;
    CHECK(!ecu_init(&ecu, &integrator, &config));
    config = (ecu_config_t){ECU_TRIGGERED, PERIOD_US, 0};
    CHECK(!ecu_init(&ecu, &integrator, &config));
    config = (ecu_config_t){(ecu_run_mode_t)7, PERIOD_US, TIMEOUT_US};
    CHECK(!ecu_init(&ecu, &integrator, &config));
    config = (ecu_config_t){ECU_TRIGGERED, PERIOD_US, TIMEOUT_US};
    CHECK(!ecu_init(&ecu, &integrator, NULL));
    ctrl_tables_t one_input = integrator;
    one_input.ny = 1;
    CHECK(!ecu_init(&ecu, &one_input, &config));
    const hal_can_frame_t f = sensor_frame(0, 1, 1);
    mock_tx_clear();
    ecu_on_frame(&ecu, &f);
    ecu_on_tick(&ecu);
    ecu_on_idle(&ecu);
    CHECK_EQ(mock_tx_count(), 0u); /* a refused ECU stays silent */
}

static uint64_t rng_state;
static uint32_t rng(void)
{
    rng_state ^= rng_state << 13;
    rng_state ^= rng_state >> 7;
    rng_state ^= rng_state << 17;
    return (uint32_t)(rng_state >> 16);
}

/* A random frame: garbage, a valid frame with random signals, or a valid frame in sequence. */
static hal_can_frame_t random_frame(uint8_t *counter)
{
    const uint32_t kind = rng() % 8u;
    if (kind == 0u) {
        hal_can_frame_t f = {0x100u, (uint8_t)(rng() % 9u), {0}};
        for (unsigned i = 0; i < 8u; ++i) {
            f.data[i] = (uint8_t)rng();
        }
        return f;
    }
    if (kind == 1u) {
        return sensor_frame((uint8_t)(rng() % 16u), (int16_t)rng(), (int16_t)rng());
    }
    *counter = (uint8_t)((*counter + 1u) % 15u);
    return sensor_frame(*counter, (int16_t)((int)(rng() % 20001u) - 10000),
                        (int16_t)((int)(rng() % 40001u) - 20000));
}

static void test_random_input_never_exceeds_fmax(void)
{
    const ctrl_tables_t *tables[2] = {&ctrl_tables, &integrator};
    rng_state = 0x243F6A8885A308D3u;
    unsigned modes_seen = 0;
    for (unsigned run = 0; run < 4u; ++run) {
        const ecu_run_mode_t mode = (run & 1u) ? ECU_PERIODIC : ECU_TRIGGERED;
        start(tables[run / 2u], mode);
        uint8_t counter = 0, expected_counter = 0;
        for (unsigned k = 0; k < 50000u; ++k) {
            mock_tx_clear();
            hal_can_frame_t f = random_frame(&counter);
            if (mode == ECU_TRIGGERED) {
                ecu_on_frame(&ecu, &f);
            } else {
                for (uint32_t n = rng() % 3u; n > 0u; --n) {
                    (void)mock_rx_push(&f);
                    f = random_frame(&counter);
                }
                mock_advance(PERIOD_US);
                ecu_on_tick(&ecu);
            }
            force_cmd_t cmd;
            CHECK(decode_force(mock_tx(0), &cmd));
            CHECK(cmd.crc_ok);
            CHECK_EQ(cmd.counter, expected_counter);
            expected_counter = (uint8_t)((expected_counter + 1u) % 15u);
            if (cmd.force > tables[run / 2u]->force_limit_raw ||
                cmd.force < -tables[run / 2u]->force_limit_raw) {
                testing_fail(__FILE__, __LINE__, "run %u step %u: force %d", run, k, cmd.force);
                return;
            }
            modes_seen |= 1u << ecu.sup.mode;
        }
    }
    CHECK_EQ(modes_seen & 0xEu, 0xEu); /* ACTIVE, FAILSAFE and RECOVERY were all reached */
}

void run_ecu_tests(void)
{
    RUN(test_every_frame_answered_with_the_controller_force);
    RUN(test_failsafe_ramps_to_zero_within_20ms);
    RUN(test_recovery_resets_the_controller);
    RUN(test_crc_error_is_answered_with_held_sample);
    RUN(test_corrupted_frames_are_not_counted_as_lost);
    RUN(test_silence_ramps_on_the_ecus_own_timer);
    RUN(test_silence_timer_edges);
    RUN(test_periodic_mode);
    RUN(test_slow_step_is_an_overrun_in_periodic_mode_only);
    RUN(test_refused_sends_are_counted);
    RUN(test_invalid_setup_is_refused);
    RUN(test_random_input_never_exceeds_fmax);
}
