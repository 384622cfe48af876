#include "golden.h"

#include <errno.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "controller.h"
#include "controller_schedule.h"
#include "controller_tables.h"
#include "golden_csv.h"
#include "testing.h"

#define FORCE_N_PER_COUNT 0.1 /* DBC ForceCmd.Force scale */

typedef struct {
    const char *path;
    long steps;
    long mismatches;
    double max_error_N;
    long max_error_step;
    bool readable;
} golden_result_t;

static golden_result_t results[64];
static int result_count;
static const golden_options_t *options;

static int32_t read_file(void *source, char *buf, size_t cap)
{
    FILE *f = source;
    const size_t got = fread(buf, 1u, cap, f);
    return ferror(f) ? -1 : (int32_t)got;
}

static void golden_file(const char *path)
{
    static golden_csv_t csv;
    golden_result_t *r = &results[result_count++];
    memset(r, 0, sizeof *r);
    r->path = path;
    FILE *f = fopen(path, "r");
    if (f == NULL) {
        testing_fail(__FILE__, __LINE__, "cannot open %s: %s", path, strerror(errno));
        return;
    }
    if (!golden_csv_open(&csv, read_file, f)) {
        testing_fail(__FILE__, __LINE__, "%s:%lu: %s", path, csv.line_no, csv.error);
        fclose(f);
        return;
    }
    r->readable = true;
    ctrl_state_t state;
    ctrl_reset(&state);
    /* codegen.verify.golden.SCHEDULE_PREFIX: the load schedule's sequence, stepped through it */
    const char *base = strrchr(path, '/');
    const bool scheduled = strncmp(base ? base + 1 : path, "schedule_", 9u) == 0;
    static sched_state_t sched;
    sched_start(&sched, &ctrl_schedule);
    golden_csv_row_t row;
    golden_csv_status_t status;
    while ((status = golden_csv_next(&csv, &row)) == GOLDEN_CSV_ROW) {
        const double force_float_N = strtod(row.force_float_N, NULL);
        if (!isfinite(force_float_N)) {
            csv.error = "force_float_N is not finite";
            status = GOLDEN_CSV_ERROR;
            break;
        }
        const int32_t y[2] = {row.defl_raw, row.acc_raw};
        const int32_t u =
            scheduled ? sched_step(&sched, &ctrl_schedule, y) : ctrl_step(&state, &ctrl_tables, y);
        if (u != row.force_raw) {
            if (r->mismatches++ == 0) {
                testing_fail(__FILE__, __LINE__, "%s:%lu: step %ld: C force %ld, golden %ld", path,
                             csv.line_no, r->steps, (long)u, (long)row.force_raw);
            }
        }
        const double error = fabs((double)u * FORCE_N_PER_COUNT - force_float_N);
        if (error > r->max_error_N) {
            r->max_error_N = error;
            r->max_error_step = r->steps;
        }
        ++r->steps;
    }
    fclose(f);
    if (status == GOLDEN_CSV_ERROR) {
        testing_fail(__FILE__, __LINE__, "%s:%lu: %s", path, csv.line_no, csv.error);
        r->readable = false;
    }
    if (r->steps == 0) {
        testing_fail(__FILE__, __LINE__, "%s: no rows", path);
    }
    CHECK_EQ(r->mismatches, 0);
    if (r->max_error_N > options->float_bound_N) {
        testing_fail(__FILE__, __LINE__, "%s: |fixed - float| %.4f N at step %ld exceeds %.4f N",
                     path, r->max_error_N, r->max_error_step, options->float_bound_N);
    }
    testing_note(
        "%ld steps, %ld mismatches, max |fixed - float| = %.4f N at step %ld (bound %.4f N)",
        r->steps, r->mismatches, r->max_error_N, r->max_error_step, options->float_bound_N);
}

static bool write_report(void)
{
    FILE *f = fopen(options->report_path, "w");
    if (f == NULL) {
        return false;
    }
    double worst = 0.0;
    fprintf(f, "{\"float_bound_N\": %.6g, \"runs\": [", options->float_bound_N);
    for (int i = 0; i < result_count; ++i) {
        const golden_result_t *r = &results[i];
        const char *base = strrchr(r->path, '/');
        fprintf(
            f,
            "%s{\"file\": \"%s\", \"steps\": %ld, \"bit_exact\": %s, \"max_float_error_N\": %.6g}",
            i ? ", " : "", base ? base + 1 : r->path, r->steps,
            (r->readable && r->mismatches == 0 && r->steps > 0) ? "true" : "false", r->max_error_N);
        worst = (r->max_error_N > worst) ? r->max_error_N : worst;
    }
    fprintf(f, "], \"max_float_error_N\": %.6g}\n", worst);
    return fclose(f) == 0;
}

static void too_many_files(const char *path)
{
    testing_fail(__FILE__, __LINE__, "%s: more than %d golden files", path,
                 (int)(sizeof results / sizeof results[0]));
}

bool golden_run_all(const golden_options_t *opts, char **paths, int count)
{
    options = opts;
    result_count = 0;
    for (int i = 0; i < count; ++i) {
        if (result_count == (int)(sizeof results / sizeof results[0])) {
            testing_run_with("golden (too many files)", too_many_files, paths[i]);
            continue;
        }
        char name[300];
        snprintf(name, sizeof name, "golden %s", paths[i]);
        testing_run_with(name, golden_file, paths[i]);
    }
    return opts->report_path == NULL || write_report();
}
