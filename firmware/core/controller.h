/* Fixed-point discrete controller, run once per sample period:
 *
 *   u_unsat = sat32(rshr(sum_j out_coef[j] * v[j], out_shift))      v = [x, y]
 *   u       = clamp(u_unsat, -force_limit_raw, +force_limit_raw)
 *   x_i    <- sat32(rshr(sum_j state_coef[i][j] * w[j], state_shift[i]))   w = [x, y, u]
 *
 * The state update uses the clamped u (the force actually applied), so saturation cannot wind up
 * the observer. Bit-exact contract: docs/architecture.md. The tables are generated
 * (firmware/generated/controller_tables.c); this code is the one algorithm that runs them. */
#ifndef CONTROLLER_H
#define CONTROLLER_H

#include <stdbool.h>
#include <stdint.h>

/* Upper bounds of the statically allocated state and of the inputs (stack use is fixed by them). */
#define CTRL_MAX_STATES 32u
#define CTRL_MAX_INPUTS 4u

typedef struct {
    uint8_t nx, ny;
    const int32_t *out_coef; /* nx + ny */
    uint8_t out_shift;
    const int32_t *state_coef;  /* nx rows of nx + ny + 1, row major */
    const uint8_t *state_shift; /* nx */
    int32_t force_limit_raw;
} ctrl_tables_t;

typedef struct {
    int32_t x[CTRL_MAX_STATES];
} ctrl_state_t;

/* true when the tables can be run: nx <= CTRL_MAX_STATES, 1 <= ny <= CTRL_MAX_INPUTS, every
 * shift <= 62, 0 <= force_limit_raw <= INT16_MAX, no NULL table that nx/ny would index. */
bool ctrl_tables_valid(const ctrl_tables_t *t);

/* x = 0 (the design's initial state). */
void ctrl_reset(ctrl_state_t *s);

/* One step: returns the clamped raw force u_k (0.1 N counts) from raw inputs y[0..ny-1] and
 * advances s to x_{k+1}. Precondition: ctrl_tables_valid(t). */
int32_t ctrl_step(ctrl_state_t *s, const ctrl_tables_t *t, const int32_t y[]);

/* The two halves of ctrl_step, for a force that is not this table's own (a crossfade of two
 * tables, firmware/core/schedule.h): ctrl_output() is the clamped u_k from x_k (s unchanged);
 * ctrl_update() advances s with the applied force u_applied, clamped to +-force_limit_raw (the
 * bound the overflow proof assumes). ctrl_step() = ctrl_output(), then ctrl_update() with it.
 * Precondition: ctrl_tables_valid(t). */
int32_t ctrl_output(const ctrl_state_t *s, const ctrl_tables_t *t, const int32_t y[]);
void ctrl_update(ctrl_state_t *s, const ctrl_tables_t *t, const int32_t y[], int32_t u_applied);

#endif
