/* ctrl_step on hand-made tables whose results are worked out in the comments, and the table
 * checks of ctrl_tables_valid(). */
#include <stddef.h>

#include "controller.h"
#include "testing.h"

/* u = x + 3 y0 - 2 y1 (Q20 coefficients), x' = rshr(x + 2 y0 + 2 u, 1). */
static const int32_t small_out[3] = {1 << 20, 3 << 20, -(2 << 20)};
static const int32_t small_state[4] = {1, 2, 0, 2};
static const uint8_t small_shift[1] = {1};

static ctrl_tables_t small_tables(int32_t force_limit)
{
    ctrl_tables_t t = {1, 2, small_out, 20, small_state, small_shift, force_limit};
    return t;
}

static void test_step_worked_example(void)
{
    const ctrl_tables_t t = small_tables(1000);
    CHECK(ctrl_tables_valid(&t));
    ctrl_state_t s;
    ctrl_reset(&s);
    const int32_t y1[2] = {10, 4}, y2[2] = {1, -1}, y3[2] = {0, 0};
    CHECK_EQ(ctrl_step(&s, &t, y1), 22); /* 30 - 8 */
    CHECK_EQ(s.x[0], 32);                /* (0 + 20 + 44) / 2 */
    CHECK_EQ(ctrl_step(&s, &t, y2), 37); /* 32 + 3 + 2 */
    CHECK_EQ(s.x[0], 54);                /* (32 + 2 + 74) / 2 */
    CHECK_EQ(ctrl_step(&s, &t, y3), 54);
    CHECK_EQ(s.x[0], 81); /* (54 + 108) / 2 */
}

static void test_state_update_uses_clamped_force(void)
{
    const ctrl_tables_t t = small_tables(50);
    ctrl_state_t s;
    ctrl_reset(&s);
    const int32_t y1[2] = {10, 4}, y2[2] = {1, -1}, y3[2] = {0, 0};
    (void)ctrl_step(&s, &t, y1);
    (void)ctrl_step(&s, &t, y2);
    CHECK_EQ(ctrl_step(&s, &t, y3), 50); /* 54 clamped */
    CHECK_EQ(s.x[0], 77);                /* (54 + 2 * 50) / 2, not (54 + 108) / 2 */
    const int32_t big[2] = {-30000, 30000};
    CHECK_EQ(ctrl_step(&s, &t, big), -50);
}

/* x0' = x1 + y0, x1' = x0: every row must read the old state. */
static void test_rows_read_the_old_state(void)
{
    static const int32_t out[4] = {0, 1, 0, 0};
    static const int32_t rows[2 * 5] = {0, 1, 1, 0, 0, 1, 0, 0, 0, 0};
    static const uint8_t shifts[2] = {0, 0};
    const ctrl_tables_t t = {2, 2, out, 0, rows, shifts, 100};
    CHECK(ctrl_tables_valid(&t));
    ctrl_state_t s;
    ctrl_reset(&s);
    const int32_t kick[2] = {5, 0}, rest[2] = {0, 0};
    CHECK_EQ(ctrl_step(&s, &t, kick), 0);
    CHECK_EQ(s.x[0], 5);
    CHECK_EQ(s.x[1], 0);
    CHECK_EQ(ctrl_step(&s, &t, rest), 0);
    CHECK_EQ(s.x[0], 0);
    CHECK_EQ(s.x[1], 5);
    CHECK_EQ(ctrl_step(&s, &t, rest), 5); /* u = x1 */
}

static void test_saturation_of_state_and_output(void)
{
    static const int32_t out[3] = {INT32_MAX, INT32_MAX, 0};
    static const int32_t rows[4] = {0, 1 << 30, 0, 0};
    static const uint8_t shifts[1] = {0};
    const ctrl_tables_t t = {1, 2, out, 0, rows, shifts, 15000};
    CHECK(ctrl_tables_valid(&t));
    ctrl_state_t s;
    ctrl_reset(&s);
    const int32_t up[2] = {30000, 0}, down[2] = {-30000, 0};
    CHECK_EQ(ctrl_step(&s, &t, up), 15000);
    CHECK_EQ(s.x[0], INT32_MAX);              /* 2^30 * 30000 saturates */
    CHECK_EQ(ctrl_step(&s, &t, down), 15000); /* INT32_MAX^2 - 2^31 * 30000 > 0 */
    CHECK_EQ(s.x[0], INT32_MIN);
    CHECK_EQ(ctrl_step(&s, &t, down), -15000);
}

static void test_passive_has_no_state(void)
{
    static const int32_t out[2] = {0, 0};
    const ctrl_tables_t t = {0, 2, out, 0, NULL, NULL, 15000};
    CHECK(ctrl_tables_valid(&t));
    ctrl_state_t s;
    ctrl_reset(&s);
    const int32_t y[2] = {1234, -4321};
    CHECK_EQ(ctrl_step(&s, &t, y), 0);
}

static void test_reset_clears_every_state(void)
{
    ctrl_state_t s;
    for (unsigned i = 0; i < CTRL_MAX_STATES; ++i) {
        s.x[i] = (int32_t)i + 1;
    }
    ctrl_reset(&s);
    for (unsigned i = 0; i < CTRL_MAX_STATES; ++i) {
        CHECK_EQ(s.x[i], 0);
    }
}

static void test_invalid_tables_are_rejected(void)
{
    static const int32_t zeros[CTRL_MAX_STATES * (CTRL_MAX_STATES + CTRL_MAX_INPUTS + 1)] = {0};
    static const uint8_t shifts[CTRL_MAX_STATES + 1] = {0};
    static const uint8_t bad_shift[1] = {63};
    static const int32_t heavy_out[5] = {INT32_MAX, INT32_MAX, INT32_MAX, 0, 0};
    static const int32_t heavy_row[4] = {0, INT32_MAX, INT32_MAX, INT32_MAX};

    CHECK(!ctrl_tables_valid(NULL));
    ctrl_tables_t t = small_tables(15000);
    CHECK(ctrl_tables_valid(&t));
    t.force_limit_raw = -1;
    CHECK(!ctrl_tables_valid(&t));
    t.force_limit_raw = INT16_MAX + 1;
    CHECK(!ctrl_tables_valid(&t));
    t = small_tables(15000);
    t.out_shift = 63;
    CHECK(!ctrl_tables_valid(&t));
    t = small_tables(15000);
    t.state_shift = bad_shift;
    CHECK(!ctrl_tables_valid(&t));
    t = small_tables(15000);
    t.ny = 0;
    CHECK(!ctrl_tables_valid(&t));
    t.ny = CTRL_MAX_INPUTS + 1u;
    CHECK(!ctrl_tables_valid(&t));
    t = small_tables(15000);
    t.out_coef = NULL;
    CHECK(!ctrl_tables_valid(&t));
    t = small_tables(15000);
    t.state_coef = NULL;
    CHECK(!ctrl_tables_valid(&t));
    t = small_tables(15000);
    t.state_shift = NULL;
    CHECK(!ctrl_tables_valid(&t));

    const ctrl_tables_t largest = {CTRL_MAX_STATES, 2, zeros, 0, zeros, shifts, 15000};
    CHECK(ctrl_tables_valid(&largest));
    ctrl_tables_t too_many = largest;
    too_many.nx = CTRL_MAX_STATES + 1u;
    CHECK(!ctrl_tables_valid(&too_many));

    /* l1 bounds: 3 states of INT32_MAX * 2^31 reach 2^63; one does not */
    const ctrl_tables_t heavy3 = {3, 2, heavy_out, 0, zeros, shifts, 15000};
    CHECK(!ctrl_tables_valid(&heavy3));
    static const int32_t one_heavy[3] = {INT32_MAX, INT32_MAX, INT32_MAX};
    static const int32_t free_row[4] = {0, 0, 0, 0};
    const ctrl_tables_t heavy1 = {1, 2, one_heavy, 0, free_row, shifts, 15000};
    CHECK(ctrl_tables_valid(&heavy1));
    static const int32_t state_heavy_rows[3 * 6] = {0, 0,         0,         0,        0,
                                                    0, INT32_MAX, INT32_MAX, INT32_MAX};
    const ctrl_tables_t heavy_state = {3, 2, zeros, 0, state_heavy_rows, shifts, 15000};
    CHECK(!ctrl_tables_valid(&heavy_state)); /* row 1: 3 * (2^31 - 1) * 2^31 >= 2^63 */
    const ctrl_tables_t inputs_only = {1, 2, heavy_out + 2, 0, heavy_row, shifts, 15000};
    CHECK(ctrl_tables_valid(&inputs_only)); /* input and force terms are only 2^31 * 2^15 */
    /* the rounding constant counts too: 2 (2^31 - 1) 2^31 + 2^(shift-1) reaches 2^63 at shift 33 */
    static const int32_t two_heavy[4] = {INT32_MAX, INT32_MAX, 0, 0};
    ctrl_tables_t rounding = {2, 2, two_heavy, 32, zeros, shifts, 15000};
    CHECK(ctrl_tables_valid(&rounding));
    rounding.out_shift = 33;
    CHECK(!ctrl_tables_valid(&rounding));
}

void run_controller_tests(void)
{
    RUN(test_step_worked_example);
    RUN(test_state_update_uses_clamped_force);
    RUN(test_rows_read_the_old_state);
    RUN(test_saturation_of_state_and_output);
    RUN(test_passive_has_no_state);
    RUN(test_reset_clears_every_state);
    RUN(test_invalid_tables_are_rejected);
}
