/* The load schedule (firmware/core/schedule.c) on hand-made tables whose forces are worked out in
 * the comments: validity checks, the one-table schedule equal to ctrl_step, a payload step that
 * switches with dwell, warm-up and a crossfade without a force jump, the restart, and the ECU
 * running it (EcuStatus.ActiveTable). The generated schedule is run by the golden runner. */
#include <stddef.h>

#include "controller_tables.h"
#include "ecu.h"
#include "frames.h"
#include "mock_hal.h"
#include "schedule.h"
#include "testing.h"

#define FMAX 15000

/* Pure gains: table A u = -defl, table B u = -3 defl (nx = 0). */
static const int32_t gain_a[2] = {-1, 0};
static const int32_t gain_b[2] = {-3, 0};
static const ctrl_tables_t table_a = {0, 2, gain_a, 0, NULL, NULL, FMAX};
static const ctrl_tables_t table_b = {0, 2, gain_b, 0, NULL, NULL, FMAX};

/* Payload p = rshr(-65536 defl, 16) = -defl (raw Q15.16 units); hand over A -> B when the
 * estimate exceeds 1000, B -> A when it drops below 500. */
#define UP   1000
#define DOWN 500
static const sched_band_t two_bands[2] = {{&table_a, 0, UP, INT32_MIN},
                                          {&table_b, 0, INT32_MAX, DOWN}};

static sched_tables_t two_tables(void)
{
    sched_tables_t t = {2, 0, -65536, 0, 4, 10, 5, 8, two_bands};
    return t;
}

static void test_validity(void)
{
    sched_tables_t t = two_tables();
    CHECK(sched_tables_valid(&t));
    CHECK(!sched_tables_valid(NULL));
    t.count = 0;
    CHECK(!sched_tables_valid(&t));
    t = two_tables();
    t.count = SCHED_MAX_TABLES + 1u;
    CHECK(!sched_tables_valid(&t));
    t = two_tables();
    t.initial = 2;
    CHECK(!sched_tables_valid(&t));
    t = two_tables();
    t.crossfade_steps = 0;
    CHECK(!sched_tables_valid(&t));
    t = two_tables();
    t.filter_shift = 0;
    CHECK(!sched_tables_valid(&t));
    t.filter_shift = 31;
    CHECK(!sched_tables_valid(&t));
    static const ctrl_tables_t other_limit = {0, 2, gain_b, 0, NULL, NULL, FMAX - 1};
    const sched_band_t mixed[2] = {{&table_a, 0, UP, INT32_MIN},
                                   {&other_limit, 0, INT32_MAX, DOWN}};
    t = two_tables();
    t.bands = mixed;
    CHECK(!sched_tables_valid(&t));
    t = two_tables();
    t.defl_gain = INT32_MIN; /* |p| up to 2^31: beyond the 2^30 the estimate is proven for */
    CHECK(!sched_tables_valid(&t));
}

/* One table that never switches is ctrl_step bit for bit (generated tables, varied inputs). */
static void test_one_table_is_ctrl_step(void)
{
    const sched_band_t one[1] = {{&ctrl_tables, 0, INT32_MAX, INT32_MIN}};
    const sched_tables_t t = {1, 0, -69600000, 43800000, 11, 0, 0, 1, one};
    CHECK(sched_tables_valid(&t));
    static sched_state_t s;
    sched_start(&s, &t);
    ctrl_state_t ref;
    ctrl_reset(&ref);
    uint32_t seed = 12345u;
    for (int k = 0; k < 3000; ++k) {
        seed = seed * 1664525u + 1013904223u;
        const int32_t y[2] = {(int32_t)(seed >> 16) - 32768, (int32_t)(seed & 0xFFFFu) - 32768};
        if (sched_step(&s, &t, y) != ctrl_step(&ref, &ctrl_tables, y)) {
            CHECK(false);
            break;
        }
    }
    CHECK_EQ(s.active, 0);
}

/* defl = -2000 from step 0: p = 2000, filt after step k about 2000 (1 - (15/16)^(k+1)), above
 * 1000 from step 10 on (1016); 10 periods of dwell (steps 10..19) start the switch; 5 of warm-up
 * (steps 20..24, u = u_a = 2000), 8 of crossfade (steps 25..32) from 2000 towards u_b = 6000 in
 * steps of 4000 / 8 = 500, then B alone. The model gives the same (tests/codegen). */
static void test_payload_step_switches_smoothly(void)
{
    const sched_tables_t t = two_tables();
    static sched_state_t s;
    sched_start(&s, &t);
    const int32_t y[2] = {-2000, 0};
    int32_t forces[40];
    uint8_t active[40];
    for (int k = 0; k < 40; ++k) {
        forces[k] = sched_step(&s, &t, y);
        active[k] = s.active;
    }
    for (int k = 0; k <= 24; ++k) {
        CHECK_EQ(forces[k], 2000); /* steady and warm-up: table A alone */
    }
    for (int k = 25; k <= 32; ++k) {
        CHECK_EQ(forces[k], 2000 + 500 * (k - 24)); /* crossfade, alpha = (n + 1) / 8 */
    }
    for (int k = 32; k < 40; ++k) {
        CHECK_EQ(forces[k], 6000);
    }
    CHECK_EQ(active[31], 0);
    CHECK_EQ(active[32], 1);
    /* the payload goes: the estimate falls below 500, B hands back to A the same way */
    const int32_t empty[2] = {0, 0};
    int steps = 0;
    while (s.active == 1u && steps < 200) {
        CHECK_EQ(sched_step(&s, &t, empty), 0); /* both tables give 0 at defl 0 */
        ++steps;
    }
    CHECK_EQ(s.active, 0);
    CHECK_EQ(steps, 43);
}

/* A restart mid-switch abandons it and keeps the estimate and the active table. */
static void test_reset_abandons_the_switch(void)
{
    const sched_tables_t t = two_tables();
    static sched_state_t s;
    sched_start(&s, &t);
    const int32_t y[2] = {-2000, 0};
    for (int k = 0; k < 22; ++k) {
        (void)sched_step(&s, &t, y);
    }
    CHECK_EQ(s.phase, SCHED_WARMUP);
    const int32_t filt = s.filt;
    sched_reset(&s);
    CHECK_EQ(s.phase, SCHED_STEADY);
    CHECK_EQ(s.active, 0);
    CHECK_EQ(s.incoming, 0);
    CHECK_EQ(s.filt, filt);
}

/* The crossfade of two clamped forces stays within the clamp at the extremes. */
static void test_crossfade_within_the_limit(void)
{
    static const int32_t up[2] = {FMAX, 0}, down[2] = {-FMAX, 0};
    static const ctrl_tables_t t_up = {0, 2, up, 0, NULL, NULL, FMAX};
    static const ctrl_tables_t t_down = {0, 2, down, 0, NULL, NULL, FMAX};
    const sched_band_t bands[2] = {{&t_up, 0, 0, INT32_MIN}, {&t_down, 0, INT32_MAX, INT32_MIN}};
    const sched_tables_t t = {2, 0, -65536, 0, 1, 0, 0, 3, bands};
    static sched_state_t s;
    sched_start(&s, &t);
    /* defl -1: table 0 gives -FMAX, table 1 +FMAX; the estimate > 0 at once, no dwell, no warm-up */
    const int32_t y[2] = {-1, 0};
    int32_t previous = sched_step(&s, &t, y);
    CHECK_EQ(previous, -FMAX);
    for (int k = 1; k < 10; ++k) {
        const int32_t u = sched_step(&s, &t, y);
        CHECK(u >= -FMAX && u <= FMAX);
        CHECK(u - previous <= 2 * FMAX / 3 + 1); /* a third of the gap per period, rounded */
        CHECK(u >= previous);
        previous = u;
    }
    CHECK_EQ(previous, FMAX);
    CHECK_EQ(s.active, 1);
}

/* A table sees the deflection from its offset, saturated to int16: gain -1 at offset 30000 and a
 * deflection of -30000 is sat16(-60000) = -32768, so u = 32768, clamped to FMAX. */
static void test_offset_saturates_to_int16(void)
{
    const sched_band_t one[1] = {{&table_a, 30000, INT32_MAX, INT32_MIN}};
    sched_tables_t t = {1, 0, 0, 0, 4, 0, 0, 1, one};
    CHECK(sched_tables_valid(&t));
    static sched_state_t s;
    sched_start(&s, &t);
    const int32_t y[2] = {-30000, 0};
    CHECK_EQ(sched_step(&s, &t, y), FMAX);
    const int32_t y2[2] = {29000, 0};
    CHECK_EQ(sched_step(&s, &t, y2), 1000); /* -(29000 - 30000) */
    const sched_band_t too_far[1] = {{&table_a, 32768, INT32_MAX, INT32_MIN}};
    t.bands = too_far;
    CHECK(!sched_tables_valid(&t));
}

/* The ECU with a schedule: forces between the two tables' and EcuStatus.ActiveTable. */
static void test_ecu_reports_the_active_table(void)
{
    static ecu_t ecu;
    mock_hal_reset();
    const ecu_config_t config = {ECU_TRIGGERED, 1000u, 200000u};
    CHECK(ecu_init(&ecu, &table_a, &config));
    sched_tables_t bad = two_tables();
    bad.crossfade_steps = 0;
    CHECK(!ecu_use_schedule(&ecu, &bad));
    CHECK(ecu.schedule == NULL);
    const sched_tables_t t = two_tables();
    CHECK(ecu_use_schedule(&ecu, &t));
    uint8_t reported = 0xFFu;
    for (unsigned k = 0; k < 60u; ++k) {
        const hal_can_frame_t f = sensor_frame((uint8_t)(k % 15u), -2000, 0);
        mock_tx_clear();
        ecu_on_frame(&ecu, &f);
        mock_advance(1000u);
        force_cmd_t cmd = {false, 0, 0, 0};
        CHECK(decode_force(mock_tx(0), &cmd));
        CHECK(cmd.force == 0 || (cmd.force >= 2000 && cmd.force <= 6000)); /* INIT: 0 */
        ecu_status_t status;
        if (mock_tx_count() > 1u && decode_status(mock_tx(1), &status)) {
            reported = status.active_table;
        }
    }
    CHECK_EQ(ecu.sched.active, 1);
    CHECK_EQ(reported, 1);
}

void run_schedule_tests(void)
{
    RUN(test_validity);
    RUN(test_one_table_is_ctrl_step);
    RUN(test_payload_step_switches_smoothly);
    RUN(test_reset_abandons_the_switch);
    RUN(test_crossfade_within_the_limit);
    RUN(test_offset_saturates_to_int16);
    RUN(test_ecu_reports_the_active_table);
}
