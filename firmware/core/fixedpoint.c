#include "fixedpoint.h"

int64_t fixed_rshr(int64_t a, uint8_t s)
{
    if (s == 0u) {
        return a;
    }
    if (s > FIXED_MAX_SHIFT) {
        s = FIXED_MAX_SHIFT;
    }
    /* a = q * 2^s + r with q = floor(a / 2^s), 0 <= r < 2^s; then round on r. For a < 0 the
     * quotient comes from -(a + 1) >= 0, which never overflows (even for INT64_MIN). */
    const int64_t q = (a >= 0) ? (a >> s) : -((-(a + 1)) >> s) - 1;
    const uint64_t r = (uint64_t)a & ((UINT64_C(1) << s) - 1u);
    const uint64_t half = UINT64_C(1) << (s - 1u);
    return q + ((r >= half) ? 1 : 0);
}

int32_t fixed_sat32(int64_t a)
{
    if (a > INT32_MAX) {
        return INT32_MAX;
    }
    if (a < INT32_MIN) {
        return INT32_MIN;
    }
    return (int32_t)a;
}

int32_t fixed_clamp(int32_t a, int32_t limit)
{
    if (limit < 0) {
        limit = 0;
    }
    if (a > limit) {
        return limit;
    }
    if (a < -limit) {
        return -limit;
    }
    return a;
}
