/* Fixed-point primitives of the controller step (docs/architecture.md, "Fixed-point controller
 * step"). Pure integer arithmetic, no implementation-defined behaviour: right shifts of negative
 * values are never used, so the result is the same on every C99 compiler and matches the Python
 * model (codegen.fixedpoint) bit for bit. */
#ifndef FIXEDPOINT_H
#define FIXEDPOINT_H

#include <stdint.h>

#define FIXED_MAX_SHIFT 62u

/* rshr(a, s) = floor((a + 2^(s-1)) / 2^s) for 1 <= s <= 62, a for s = 0: round to nearest, ties
 * towards +infinity. Q formats: a is a Q(63-s).s number (any int64), the result its Q63.0 rounding,
 * |result| <= 2^(63-s). Width: the quotient and remainder are formed separately (remainder in
 * uint64), so a + 2^(s-1) is never computed and nothing can overflow; no saturation is needed.
 * s > 62 is treated as 62. */
int64_t fixed_rshr(int64_t a, uint8_t s);

/* sat32(a): Q63.0 int64 to Q31.0 int32, saturating at INT32_MIN and INT32_MAX. */
int32_t fixed_sat32(int64_t a);

/* clamp(a, -limit, +limit): Q31.0 in and out (same scale), saturating at +-limit; a negative limit
 * is treated as 0. Symmetric, so INT32_MIN can never come out for limit <= INT32_MAX. */
int32_t fixed_clamp(int32_t a, int32_t limit);

#endif
