/* rshr_sat32 / clamp at every edge, and rshr_sat32 against an exact double-word reference. */
#include <stdint.h>

#include "fixedpoint.h"
#include "testing.h"

/* floor((a + 2^(s-1)) / 2^s), s in 1..63, exactly: a sign-extended to 128-bit two's complement
 * in two uint64 words (hi:lo), 2^(s-1) added with carry, then an arithmetic right shift, which
 * is the floor. No __int128, so the suite runs the same at -m32 and on the 32-bit target; and
 * add-then-shift in double width is not the method the firmware uses. */
static int64_t reference_rshr(int64_t a, unsigned s)
{
    if (s == 0u) {
        return a;
    }
    const uint64_t half = UINT64_C(1) << (s - 1u);
    uint64_t hi = a < 0 ? UINT64_MAX : 0u;
    uint64_t lo = (uint64_t)a + half;
    if (lo < half) {
        ++hi; /* carry out of the low word */
    }
    /* The quotient fits in int64, so the low word of (hi:lo) >> s is all of it. */
    const uint64_t q = (lo >> s) | (hi << (64u - s));
    return (q <= (uint64_t)INT64_MAX) ? (int64_t)q : -(int64_t)(~q) - 1;
}

/* sat32 of the exact rounding shift. */
static int32_t reference(int64_t a, unsigned s)
{
    const int64_t q = reference_rshr(a, s);
    return (q > INT32_MAX) ? INT32_MAX : (q < INT32_MIN) ? INT32_MIN : (int32_t)q;
}

/* base * 2^s + offset into *out; 0 when it leaves int64 (then that edge does not exist). */
static int edge(int64_t base, unsigned s, int64_t offset, int64_t *out)
{
    int64_t scaled;
    return !__builtin_mul_overflow(base, INT64_C(1) << s, &scaled) &&
           !__builtin_add_overflow(scaled, offset, out);
}

/* The largest a the precondition a + 2^(s-1) <= INT64_MAX allows. */
static int64_t largest(unsigned s)
{
    return (s == 0u) ? INT64_MAX : INT64_MAX - (INT64_C(1) << (s - 1u));
}

static void test_shift_zero_saturates_only(void)
{
    CHECK_EQ(fixed_rshr_sat32(-7, 0), -7);
    CHECK_EQ(fixed_rshr_sat32(INT32_MAX, 0), INT32_MAX);
    CHECK_EQ(fixed_rshr_sat32((int64_t)INT32_MAX + 1, 0), INT32_MAX);
    CHECK_EQ(fixed_rshr_sat32(INT32_MIN, 0), INT32_MIN);
    CHECK_EQ(fixed_rshr_sat32((int64_t)INT32_MIN - 1, 0), INT32_MIN);
    CHECK_EQ(fixed_rshr_sat32(INT64_MIN, 0), INT32_MIN);
    CHECK_EQ(fixed_rshr_sat32(INT64_MAX, 0), INT32_MAX);
}

static void test_ties_go_up(void)
{
    CHECK_EQ(fixed_rshr_sat32(1, 1), 1);                         /* 0.5 -> 1 */
    CHECK_EQ(fixed_rshr_sat32(-1, 1), 0);                        /* -0.5 -> 0 */
    CHECK_EQ(fixed_rshr_sat32(3, 1), 2);                         /* 1.5 -> 2 */
    CHECK_EQ(fixed_rshr_sat32(-3, 1), -1);                       /* -1.5 -> -1 */
    CHECK_EQ(fixed_rshr_sat32(-5, 2), -1);                       /* -1.25 -> -1 */
    CHECK_EQ(fixed_rshr_sat32(-6, 2), -1);                       /* -1.5 -> -1 */
    CHECK_EQ(fixed_rshr_sat32(-7, 2), -2);                       /* -1.75 -> -2 */
    CHECK_EQ(fixed_rshr_sat32(6, 2), 2);                         /* 1.5 -> 2 */
    CHECK_EQ(fixed_rshr_sat32(5, 2), 1);                         /* 1.25 -> 1 */
    CHECK_EQ(fixed_rshr_sat32(-(INT64_C(1) << 40), 41), 0);      /* -0.5 -> 0 (wide path) */
    CHECK_EQ(fixed_rshr_sat32(-(INT64_C(1) << 40) - 1, 41), -1); /* just below -0.5 */
}

/* The int32 edges on both sides of the saturation, for the word path (s <= 31) and the wide one. */
static void test_saturation_edges(void)
{
    for (unsigned s = 1; s <= 62u; ++s) {
        const int64_t half = INT64_C(1) << (s - 1u);
        /* a whose rounding is exactly INT32_MAX, INT32_MAX + 1, INT32_MIN, INT32_MIN - 1 */
        const int64_t bases[] = {INT32_MAX, INT32_MAX, INT32_MAX, INT32_MIN, INT32_MIN};
        const int64_t offsets[] = {-half, half - 1, half, -half, -half - 1};
        for (unsigned k = 0; k < sizeof bases / sizeof bases[0]; ++k) {
            int64_t a;
            if (edge(bases[k], s, offsets[k], &a) && a <= largest(s)) {
                CHECK_EQ(fixed_rshr_sat32(a, (uint8_t)s), reference(a, s));
            }
        }
        CHECK_EQ(fixed_rshr_sat32(INT64_MIN, (uint8_t)s), reference(INT64_MIN, s));
        CHECK_EQ(fixed_rshr_sat32(largest(s), (uint8_t)s), reference(largest(s), s));
    }
    CHECK_EQ(fixed_rshr_sat32(largest(62), 62), 1); /* (2^63 - 1) / 2^62 */
    CHECK_EQ(fixed_rshr_sat32(INT64_MIN, 62), -2);
    CHECK_EQ(fixed_rshr_sat32(INT64_MIN, 1), INT32_MIN);
    CHECK_EQ(fixed_rshr_sat32(largest(31), 31), INT32_MAX);
}

static void test_matches_exact_reference(void)
{
    uint64_t seed = 0x9E3779B97F4A7C15u;
    for (unsigned i = 0; i < 400000u; ++i) {
        seed ^= seed << 13;
        seed ^= seed >> 7;
        seed ^= seed << 17;
        int64_t a = (int64_t)(seed >> (1u + i % 63u)); /* magnitudes from 2^62 down to 0 */
        a = (i & 1u) ? -a - 1 : a;
        const unsigned s = (i / 2u) % 63u;
        if (a > largest(s)) {
            continue;
        }
        if (fixed_rshr_sat32(a, (uint8_t)s) != reference(a, s)) {
            testing_fail(__FILE__, __LINE__, "rshr_sat32(%lld, %u): got %ld, want %ld",
                         (long long)a, s, (long)fixed_rshr_sat32(a, (uint8_t)s),
                         (long)reference(a, s));
            return;
        }
    }
    for (unsigned s = 0; s <= 62u; ++s) {
        const int64_t edges[] = {INT64_MIN, INT64_MIN + 1, -1, 0, 1, largest(s) - 1, largest(s)};
        for (unsigned k = 0; k < sizeof edges / sizeof edges[0]; ++k) {
            CHECK_EQ(fixed_rshr_sat32(edges[k], (uint8_t)s), reference(edges[k], s));
        }
    }
}

static void test_clamp_edges(void)
{
    CHECK_EQ(fixed_clamp(15000, 15000), 15000);
    CHECK_EQ(fixed_clamp(15001, 15000), 15000);
    CHECK_EQ(fixed_clamp(-15000, 15000), -15000);
    CHECK_EQ(fixed_clamp(-15001, 15000), -15000);
    CHECK_EQ(fixed_clamp(INT32_MIN, 15000), -15000);
    CHECK_EQ(fixed_clamp(INT32_MAX, 15000), 15000);
    CHECK_EQ(fixed_clamp(7, 0), 0);
    CHECK_EQ(fixed_clamp(7, -5), 0);
    CHECK_EQ(fixed_clamp(INT32_MIN, INT32_MAX), -INT32_MAX);
    CHECK_EQ(fixed_clamp(-42, 100), -42);
}

void run_fixedpoint_tests(void)
{
    RUN(test_shift_zero_saturates_only);
    RUN(test_ties_go_up);
    RUN(test_saturation_edges);
    RUN(test_matches_exact_reference);
    RUN(test_clamp_edges);
}
