/* Golden-vector tests: each CSV (golden_csv.h: one row per step from x = 0, written by codegen)
 * is run through ctrl_step() with the generated ctrl_tables; a file named schedule_* through
 * sched_step() with the generated ctrl_schedule. */
#ifndef GOLDEN_H
#define GOLDEN_H

#include <stdbool.h>

typedef struct {
    double float_bound_N;    /* allowed |fixed - float| force */
    const char *report_path; /* JSON summary of the runs, or NULL */
} golden_options_t;

/* One test per path; false only when the report cannot be written. */
bool golden_run_all(const golden_options_t *options, char **paths, int count);

#endif
