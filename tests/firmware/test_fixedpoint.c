/* rshr / sat32 / clamp at every edge, and rshr against an exact double-word reference. */
#include <stdint.h>

#include "fixedpoint.h"
#include "testing.h"

/* floor((a + 2^(s-1)) / 2^s), s in 1..63, exactly: a sign-extended to 128-bit two's complement
 * in two uint64 words (hi:lo), 2^(s-1) added with carry, then an arithmetic right shift, which
 * is the floor. No __int128, so the suite runs the same at -m32 and on the 32-bit target; and
 * add-then-shift in double width is not the method fixed_rshr uses (quotient, then remainder). */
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

static void test_rshr_shift_zero_is_identity(void)
{
    CHECK_EQ(fixed_rshr(INT64_MIN, 0), INT64_MIN);
    CHECK_EQ(fixed_rshr(INT64_MAX, 0), INT64_MAX);
    CHECK_EQ(fixed_rshr(-7, 0), -7);
}

static void test_rshr_ties_go_up(void)
{
    CHECK_EQ(fixed_rshr(1, 1), 1);    /* 0.5 -> 1 */
    CHECK_EQ(fixed_rshr(-1, 1), 0);   /* -0.5 -> 0 */
    CHECK_EQ(fixed_rshr(3, 1), 2);    /* 1.5 -> 2 */
    CHECK_EQ(fixed_rshr(-3, 1), -1);  /* -1.5 -> -1 */
    CHECK_EQ(fixed_rshr(-5, 2), -1);  /* -1.25 -> -1 */
    CHECK_EQ(fixed_rshr(-6, 2), -1);  /* -1.5 -> -1 */
    CHECK_EQ(fixed_rshr(-7, 2), -2);  /* -1.75 -> -2 */
    CHECK_EQ(fixed_rshr(6, 2), 2);    /* 1.5 -> 2 */
    CHECK_EQ(fixed_rshr(5, 2), 1);    /* 1.25 -> 1 */
}

static void test_rshr_extremes(void)
{
    CHECK_EQ(fixed_rshr(INT64_MAX, 1), INT64_C(4611686018427387904)); /* 2^62: no overflow */
    CHECK_EQ(fixed_rshr(INT64_MIN, 1), INT64_MIN / 2);
    CHECK_EQ(fixed_rshr(INT64_MAX, 62), 2);
    CHECK_EQ(fixed_rshr(INT64_MIN, 62), -2);
    CHECK_EQ(fixed_rshr(INT64_MIN + 1, 62), -2);
    CHECK_EQ(fixed_rshr(-(INT64_C(1) << 61), 62), 0);       /* -0.5 -> 0 */
    CHECK_EQ(fixed_rshr(-(INT64_C(1) << 61) - 1, 62), -1);  /* just below -0.5 */
    CHECK_EQ(fixed_rshr((INT64_C(1) << 61) - 1, 62), 0);
    CHECK_EQ(fixed_rshr(INT64_C(1) << 61, 62), 1);
    CHECK_EQ(fixed_rshr(12345, 63), fixed_rshr(12345, 62)); /* out-of-contract shift: 62 */
}

static void test_rshr_matches_exact_reference(void)
{
    uint64_t seed = 0x9E3779B97F4A7C15u;
    for (unsigned i = 0; i < 200000u; ++i) {
        seed ^= seed << 13;
        seed ^= seed >> 7;
        seed ^= seed << 17;
        int64_t a = (int64_t)(seed >> (1u + i % 63u)); /* magnitudes from 2^62 down to 0 */
        a = (i & 1u) ? -a - 1 : a;
        const unsigned s = i % 63u;
        if (fixed_rshr(a, (uint8_t)s) != reference_rshr(a, s)) {
            testing_fail(__FILE__, __LINE__, "rshr(%lld, %u): got %lld, want %lld", (long long)a, s,
                         (long long)fixed_rshr(a, (uint8_t)s), (long long)reference_rshr(a, s));
            return;
        }
    }
    for (unsigned s = 0; s <= 62u; ++s) {
        const int64_t edges[] = {INT64_MIN, INT64_MIN + 1, -1, 0, 1, INT64_MAX - 1, INT64_MAX};
        for (unsigned k = 0; k < sizeof edges / sizeof edges[0]; ++k) {
            CHECK_EQ(fixed_rshr(edges[k], (uint8_t)s), reference_rshr(edges[k], s));
        }
    }
}

static void test_sat32_edges(void)
{
    CHECK_EQ(fixed_sat32(0), 0);
    CHECK_EQ(fixed_sat32(INT32_MAX), INT32_MAX);
    CHECK_EQ(fixed_sat32((int64_t)INT32_MAX + 1), INT32_MAX);
    CHECK_EQ(fixed_sat32(INT32_MIN), INT32_MIN);
    CHECK_EQ(fixed_sat32((int64_t)INT32_MIN - 1), INT32_MIN);
    CHECK_EQ(fixed_sat32(INT64_MAX), INT32_MAX);
    CHECK_EQ(fixed_sat32(INT64_MIN), INT32_MIN);
    CHECK_EQ(fixed_sat32(-123456), -123456);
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
    RUN(test_rshr_shift_zero_is_identity);
    RUN(test_rshr_ties_go_up);
    RUN(test_rshr_extremes);
    RUN(test_rshr_matches_exact_reference);
    RUN(test_sat32_edges);
    RUN(test_clamp_edges);
}
