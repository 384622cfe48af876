/* Fixed-point primitives of the controller step (docs/architecture.md, "Fixed-point controller
 * step"). Pure integer arithmetic, no implementation-defined behaviour: right shifts of negative
 * values are never used, so the result is the same on every C99 compiler and matches the Python
 * model (codegen.fixedpoint) bit for bit. */
#ifndef FIXEDPOINT_H
#define FIXEDPOINT_H

#include <stdint.h>

#define FIXED_MAX_SHIFT 62u

/* rshr(a, s) = floor((a + 2^(s-1)) / 2^s) for 1 <= s <= 62, a for s = 0: round to nearest, ties
 * towards +infinity. In: int64 a (any value), shift s in 0..62 (larger s is treated as 62). Out: int64,
 * |result| <= 2^(63-s). The sum a + 2^(s-1) is formed in uint64 (modulo 2^64, well defined) so
 * that it cannot overflow; no saturation is needed because the quotient always fits. */
int64_t fixed_rshr(int64_t a, uint8_t s);

/* sat32(a): a clamped to [INT32_MIN, INT32_MAX]. In: int64; out: int32; saturates at both ends. */
int32_t fixed_sat32(int64_t a);

/* clamp(a, -limit, +limit) for limit >= 0. In/out int32; a negative limit is treated as 0. */
int32_t fixed_clamp(int32_t a, int32_t limit);

#endif
