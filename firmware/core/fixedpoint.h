/* Fixed-point primitives of the controller step (docs/architecture.md, "Fixed-point controller
 * step"). Pure integer arithmetic, no implementation-defined behaviour: right shifts of negative
 * values and conversions of out-of-range values to a signed type are never used, so the result is
 * the same on every C99 compiler and matches the Python model (codegen.implement.fixedpoint) bit
 * for bit. Inline: they sit in the innermost part of the control step. */
#ifndef FIXEDPOINT_H
#define FIXEDPOINT_H

#include <stdint.h>

#define FIXED_MAX_SHIFT 62u

#define FIXED_BIAS63 (UINT64_C(1) << 63)
#define FIXED_BIAS31 (UINT32_C(1) << 31)

/* The int32 whose two's-complement bit pattern is b (b ^ 2^31 is b + 2^31 mod 2^32, in range). */
static inline int32_t fixed_from_bits32(uint32_t b)
{
    return (int32_t)((int64_t)(b ^ FIXED_BIAS31) - (int64_t)FIXED_BIAS31);
}

/* sat32(rshr(a, s)) with rshr(a, s) = floor((a + 2^(s-1)) / 2^s) (round to nearest, ties towards
 * +infinity) for 1 <= s <= 62 and rshr(a, 0) = a.
 *
 * Q formats: a is a Q(63-s).s number, the result its Q31.0 rounding. Width: a + 2^(s-1) is formed
 * in uint64 with a bias of 2^63, b = a + 2^(s-1) + 2^63 (in [0, 2^64) by the precondition), so
 * floor(b / 2^s) = rshr(a, s) + 2^(63-s) needs only logical shifts. Saturation at INT32_MIN and
 * INT32_MAX. Precondition: a + 2^(s-1) <= INT64_MAX (ctrl_tables_valid() proves it for every
 * accumulator of ctrl_step), s <= 62.
 *
 * For 1 <= s <= 31 (every row of the generated tables) the result is read from the two 32-bit
 * words of b: with h = hi(b) - 2^31 (the signed high word), rshr(a, s) = h 2^(32-s) + lo(b) / 2^s
 * lies in int32 exactly when -2^(s-1) <= h < 2^(s-1), and its bits are then
 * (hi(b) << (32-s)) | (lo(b) >> s). */
static inline int32_t fixed_rshr_sat32(int64_t a, uint8_t s)
{
    if ((unsigned)s - 1u < 31u) {
        const uint32_t half = UINT32_C(1) << (s - 1u);
        const uint64_t b = (uint64_t)a + FIXED_BIAS63 + half;
        const uint32_t hi = (uint32_t)(b >> 32);
        const uint32_t lo = (uint32_t)b;
        if (hi - (FIXED_BIAS31 - half) < 2u * half) {
            return fixed_from_bits32((hi << (32u - s)) | (lo >> s));
        }
        return (hi >= FIXED_BIAS31) ? INT32_MAX : INT32_MIN;
    }
    /* s = 0 or 32..62: the same in 64 bits, q = rshr(a, s) + off, off = 2^(63-s). */
    const uint64_t q = ((uint64_t)a + FIXED_BIAS63 + ((UINT64_C(1) << s) >> 1)) >> s;
    const uint64_t off = FIXED_BIAS63 >> s;
    const uint64_t t = q - off + FIXED_BIAS31; /* rshr + 2^31, in [0, 2^32) iff it fits int32 */
    if (t <= UINT32_MAX) {
        return fixed_from_bits32((uint32_t)t ^ FIXED_BIAS31);
    }
    return (q < off) ? INT32_MIN : INT32_MAX;
}

/* clamp(a, -limit, +limit): Q31.0 in and out (same scale), saturating at +-limit; a negative limit
 * is treated as 0. Symmetric, so INT32_MIN can never come out for limit <= INT32_MAX. */
static inline int32_t fixed_clamp(int32_t a, int32_t limit)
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

#endif
