#include "schedule.h"

#include <stddef.h>

#include "fixedpoint.h"

static uint64_t magnitude(int32_t c)
{
    return (c < 0) ? (uint64_t)(-(int64_t)c) : (uint64_t)c;
}

bool sched_tables_valid(const sched_tables_t *t)
{
    if (t == NULL || t->bands == NULL || t->count == 0u || t->count > SCHED_MAX_TABLES ||
        t->initial >= t->count || t->filter_shift == 0u || t->filter_shift > 30u ||
        t->crossfade_steps == 0u) {
        return false;
    }
    for (unsigned i = 0; i < t->count; ++i) {
        const ctrl_tables_t *table = t->bands[i].table;
        if (!ctrl_tables_valid(table) || table->ny != t->bands[0].table->ny ||
            table->force_limit_raw != t->bands[0].table->force_limit_raw ||
            t->bands[i].defl_offset < -INT16_MAX || t->bands[i].defl_offset > INT16_MAX) {
            return false;
        }
    }
    /* |p| <= (|defl_gain| 2^15 + |force_gain| force_limit + 2^15) / 2^16 < 2^30 */
    const uint64_t p_max = (magnitude(t->defl_gain) << 15) +
                           magnitude(t->force_gain) * (uint64_t)t->bands[0].table->force_limit_raw +
                           (UINT64_C(1) << 15);
    return (p_max >> SCHED_GAIN_SHIFT) < (UINT64_C(1) << 30);
}

static void reset_tables(sched_state_t *s)
{
    for (unsigned i = 0; i < SCHED_MAX_TABLES; ++i) {
        ctrl_reset(&s->x[i]);
    }
}

void sched_start(sched_state_t *s, const sched_tables_t *t)
{
    s->filt = 0;
    s->active = t->initial;
    reset_tables(s);
    sched_reset(s);
}

void sched_reset(sched_state_t *s)
{
    reset_tables(s);
    s->incoming = s->active;
    s->phase = SCHED_STEADY;
    s->count = 0;
    s->dwell = 0;
}

/* filt + rshr(p - filt, shift), p = rshr(defl_gain * defl + force_gain * u, 16). Q formats: defl,
 * u Q15.0 counts, the gains kg Q(-1).32 per count, p and filt Q15.16 kg in int32. Width: each
 * product below 2^31 * 2^15, the sum in int64 (sched_tables_valid() bounds |p| below 2^30); the
 * difference p - filt needs 32 bits, int64; the new filt lies between the old one and p, so it
 * fits int32 again (no saturation can occur). */
static int32_t estimate(const sched_tables_t *t, int32_t filt, int32_t defl, int32_t u)
{
    const int64_t sum = (int64_t)t->defl_gain * defl + (int64_t)t->force_gain * u;
    const int32_t p = fixed_rshr_sat32(sum, SCHED_GAIN_SHIFT);
    return filt + fixed_rshr_sat32((int64_t)p - filt, t->filter_shift);
}

/* u_a + rshr((u_b - u_a) * alpha, 15). Q formats: forces Q15.0 counts, alpha Q0.15 in 0..2^15.
 * Width: |u_b - u_a| <= 2 * force_limit_raw < 2^16, the product below 2^31, formed in int64; the
 * result lies between u_a and u_b (rounding to nearest keeps it inside the interval of two
 * integers), so |u| <= force_limit_raw without saturation. */
static int32_t blend(int32_t u_a, int32_t u_b, int32_t alpha)
{
    return u_a + fixed_rshr_sat32((int64_t)(u_b - u_a) * alpha, SCHED_ALPHA_BITS);
}

static uint8_t wanted(const sched_state_t *s, const sched_tables_t *t)
{
    const sched_band_t *band = &t->bands[s->active];
    if (s->filt > band->up_above && s->active + 1u < t->count) {
        return (uint8_t)(s->active + 1u);
    }
    if (s->filt < band->down_below && s->active > 0u) {
        return (uint8_t)(s->active - 1u);
    }
    return s->active;
}

static void sequence(sched_state_t *s, const sched_tables_t *t)
{
    if (s->phase == SCHED_STEADY) {
        const uint8_t want = wanted(s, t);
        if (want == s->active) {
            s->dwell = 0;
            return;
        }
        if (s->dwell < UINT16_MAX) {
            ++s->dwell;
        }
        if (s->dwell >= t->dwell_steps) {
            s->incoming = want;
            s->dwell = 0;
            s->count = 0;
            ctrl_reset(&s->x[want]);
            s->phase = (t->warmup_steps > 0u) ? SCHED_WARMUP : SCHED_CROSSFADE;
        }
        return;
    }
    ++s->count;
    if (s->phase == SCHED_WARMUP && s->count >= t->warmup_steps) {
        s->phase = SCHED_CROSSFADE;
        s->count = 0;
    } else if (s->phase == SCHED_CROSSFADE && s->count >= t->crossfade_steps) {
        s->active = s->incoming;
        s->phase = SCHED_STEADY;
        s->count = 0;
    }
}

/* Table `band`'s inputs: the deflection from its offset, saturated to the int16 range its proof
 * assumes (the difference of two int16 values fits int32), the rest as measured. */
static void table_inputs(const sched_band_t *band, unsigned ny, const int32_t y[],
                         int32_t out[CTRL_MAX_INPUTS])
{
    const int32_t d = y[0] - band->defl_offset;
    out[0] = (d > INT16_MAX) ? INT16_MAX : ((d < INT16_MIN) ? INT16_MIN : d);
    for (unsigned j = 1; j < ny; ++j) {
        out[j] = y[j];
    }
}

/* Cost: one table step when steady, two plus a division during a switch (warm-up, crossfade);
 * the worst case is twice the largest table's step plus a few dozen instructions. */
int32_t sched_step(sched_state_t *s, const sched_tables_t *t, const int32_t y[])
{
    const ctrl_tables_t *a = t->bands[s->active].table;
    const bool switching = s->phase != SCHED_STEADY;
    int32_t ya[CTRL_MAX_INPUTS];
    table_inputs(&t->bands[s->active], a->ny, y, ya);
    int32_t u = ctrl_output(&s->x[s->active], a, ya);
    if (switching) {
        const ctrl_tables_t *b = t->bands[s->incoming].table;
        int32_t yb[CTRL_MAX_INPUTS];
        table_inputs(&t->bands[s->incoming], b->ny, y, yb);
        const int32_t u_b = ctrl_output(&s->x[s->incoming], b, yb);
        if (s->phase == SCHED_CROSSFADE) {
            const int32_t alpha =
                (int32_t)((((uint32_t)s->count + 1u) << SCHED_ALPHA_BITS) / t->crossfade_steps);
            u = blend(u, u_b, alpha);
        }
        ctrl_update(&s->x[s->incoming], b, yb, u);
    }
    ctrl_update(&s->x[s->active], a, ya, u);
    s->filt = estimate(t, s->filt, y[0], u);
    sequence(s, t);
    return u;
}
