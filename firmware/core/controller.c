#include "controller.h"

#include <stddef.h>

#include "controller_tables.h"
#include "fixedpoint.h"

/* Largest |x_j| (sat32), |y_j| (int16 DBC signals) the overflow bound assumes. */
#define STATE_BOUND (UINT64_C(1) << 31)
#define INPUT_BOUND (UINT64_C(1) << 15)
#define SUM_LIMIT   (UINT64_C(1) << 63)

/* |c| as uint64 (well defined for INT32_MIN too). */
static uint64_t magnitude(int32_t c)
{
    return (c < 0) ? (uint64_t)(-(int64_t)c) : (uint64_t)c;
}

/* Adds |c| * bound to *sum; false once the l1 bound of an int64 sum reaches 2^63. Each product is
 * below 2^32 * 2^31, so only the running sum needs the check. */
static bool add_bound(uint64_t *sum, int32_t c, uint64_t bound)
{
    *sum += magnitude(c) * bound;
    return *sum < SUM_LIMIT;
}

/* The l1 bound of 2^(shift-1) + sum_j coef[j] * w[j] over w = [x (nx), y (ny), u (with_u)] stays
 * below 2^63, so no int64 accumulation in ctrl_step can overflow, and neither can its rounding
 * (fixed_rshr_sat32's precondition). */
static bool row_fits(const int32_t *coef, unsigned nx, unsigned ny, bool with_u,
                     int32_t force_limit, uint8_t shift)
{
    uint64_t sum = (shift == 0u) ? 0u : (UINT64_C(1) << (shift - 1u));
    bool fits = true;
    for (unsigned j = 0; j < nx; ++j) {
        fits = fits && add_bound(&sum, coef[j], STATE_BOUND);
    }
    for (unsigned j = 0; j < ny; ++j) {
        fits = fits && add_bound(&sum, coef[nx + j], INPUT_BOUND);
    }
    if (with_u) {
        fits = fits && add_bound(&sum, coef[nx + ny], (uint64_t)force_limit);
    }
    return fits;
}

bool ctrl_tables_valid(const ctrl_tables_t *t)
{
    if (t == NULL || t->nx > CTRL_MAX_STATES || t->ny == 0u || t->ny > CTRL_MAX_INPUTS ||
        t->out_coef == NULL || t->out_shift > FIXED_MAX_SHIFT || t->force_limit_raw < 0 ||
        t->force_limit_raw > INT16_MAX) {
        return false;
    }
    if (t->nx > 0u && (t->state_coef == NULL || t->state_shift == NULL)) {
        return false;
    }
    if (!row_fits(t->out_coef, t->nx, t->ny, false, t->force_limit_raw, t->out_shift)) {
        return false;
    }
    const unsigned row_len = (unsigned)t->nx + t->ny + 1u;
    for (unsigned i = 0; i < t->nx; ++i) {
        if (t->state_shift[i] > FIXED_MAX_SHIFT ||
            !row_fits(&t->state_coef[i * row_len], t->nx, t->ny, true, t->force_limit_raw,
                      t->state_shift[i])) {
            return false;
        }
    }
    return true;
}

void ctrl_reset(ctrl_state_t *s)
{
    for (unsigned i = 0; i < CTRL_MAX_STATES; ++i) {
        s->x[i] = 0;
    }
}

/* sum_j coef[j] * x[j] + sum_j coef[nx + j] * y[j]. Q formats: coef[j] carries its row's 2^shift
 * (Q(31-shift).shift), x, y are integers, so the sum is Q(63-shift).shift. Width: int32 x int32
 * products (< 2^62 each) into an int64 accumulator (one SMLAL each on a Cortex-M4), no saturation:
 * ctrl_tables_valid() has proved the l1 bound below 2^63 for |x| <= 2^31, |y| <= 2^15. */
static inline int64_t dot_state_input(const int32_t *coef, const int32_t *x, unsigned nx,
                                      const int32_t *y, unsigned ny)
{
    int64_t acc = 0;
    for (unsigned j = 0; j < nx; ++j) {
        acc += (int64_t)coef[j] * x[j];
    }
    for (unsigned j = 0; j < ny; ++j) {
        acc += (int64_t)coef[nx + j] * y[j];
    }
    return acc;
}

/* The step for nx states and ny inputs with the given row shifts. Q formats: y (raw sensor
 * counts) and u (raw force counts, 0.1 N) are Q15.0 values held in int32; each state x_i is an
 * int32 whose scale codegen chose (summary.json); every coefficient row is Q(31-shift).shift. Each
 * sum is an int64 Q(63-shift).shift accumulator (the force term |u| <= force_limit_raw is inside
 * the proven bound too), brought back to integers by rshr (round to nearest, ties up) and
 * saturated to int32 (fixed_rshr_sat32), the force then saturated at +-force_limit_raw. */
static inline int32_t output(const ctrl_state_t *s, const ctrl_tables_t *t, const int32_t y[],
                             unsigned nx, unsigned ny, uint8_t out_shift)
{
    return fixed_clamp(fixed_rshr_sat32(dot_state_input(t->out_coef, s->x, nx, y, ny), out_shift),
                       t->force_limit_raw);
}

static inline void update(ctrl_state_t *s, const ctrl_tables_t *t, const int32_t y[], int32_t u,
                          unsigned nx, unsigned ny, const uint8_t state_shift[])
{
    const unsigned row_len = nx + ny + 1u;
    int32_t next[CTRL_MAX_STATES];
    for (unsigned i = 0; i < nx; ++i) {
        const int32_t *row = &t->state_coef[i * row_len];
        const int64_t acc = dot_state_input(row, s->x, nx, y, ny) + (int64_t)row[nx + ny] * u;
        next[i] = fixed_rshr_sat32(acc, state_shift[i]);
    }
    for (unsigned i = 0; i < nx; ++i) {
        s->x[i] = next[i];
    }
}

static inline int32_t step(ctrl_state_t *s, const ctrl_tables_t *t, const int32_t y[], unsigned nx,
                           unsigned ny, uint8_t out_shift, const uint8_t state_shift[])
{
    const int32_t u = output(s, t, y, nx, ny, out_shift);
    update(s, t, y, u, nx, ny, state_shift);
    return u;
}

static const uint8_t generated_state_shift[CTRL_NX] = CTRL_STATE_SHIFTS;

/* The generated tables take the step with their dimensions and shifts as constants, which the
 * compiler turns into a straight run of multiply-accumulates and constant shifts; any other valid
 * tables (tests, a passive controller) take the same step with run-time bounds and shifts. */
int32_t ctrl_step(ctrl_state_t *s, const ctrl_tables_t *t, const int32_t y[])
{
    if (t == &ctrl_tables) {
        return step(s, t, y, CTRL_NX, CTRL_NY, CTRL_OUT_SHIFT, generated_state_shift);
    }
    return step(s, t, y, t->nx, t->ny, t->out_shift, t->state_shift);
}

/* The halves run the schedule's tables, which all have the generated tables' inputs: with that
 * count as a constant the input terms are a straight run too. */
int32_t ctrl_output(const ctrl_state_t *s, const ctrl_tables_t *t, const int32_t y[])
{
    if (t->ny == CTRL_NY) {
        return output(s, t, y, t->nx, CTRL_NY, t->out_shift);
    }
    return output(s, t, y, t->nx, t->ny, t->out_shift);
}

void ctrl_update(ctrl_state_t *s, const ctrl_tables_t *t, const int32_t y[], int32_t u_applied)
{
    const int32_t u = fixed_clamp(u_applied, t->force_limit_raw);
    if (t->ny == CTRL_NY) {
        update(s, t, y, u, t->nx, CTRL_NY, t->state_shift);
    } else {
        update(s, t, y, u, t->nx, t->ny, t->state_shift);
    }
}
