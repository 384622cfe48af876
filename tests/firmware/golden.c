#include "golden.h"

#include <errno.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "controller.h"
#include "controller_tables.h"
#include "testing.h"

#define FORCE_N_PER_COUNT 0.1 /* DBC ForceCmd.Force scale */
#define HEADER "defl_raw,acc_raw,force_raw,force_float_N"
#define MAX_LINE 256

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

/* Strict integer field: whole token, in [lo, hi]. */
static bool parse_long(const char *text, long lo, long hi, long *out)
{
    char *end = NULL;
    errno = 0;
    const long v = strtol(text, &end, 10);
    if (end == text || *end != '\0' || errno != 0 || v < lo || v > hi) {
        return false;
    }
    *out = v;
    return true;
}

static bool parse_row(char *line, long values[3], double *force_float_N)
{
    char *fields[4];
    int n = 0;
    for (char *tok = strtok(line, ",\r\n"); tok != NULL; tok = strtok(NULL, ",\r\n")) {
        if (n == 4) {
            return false;
        }
        fields[n++] = tok;
    }
    if (n != 4 || !parse_long(fields[0], INT16_MIN, INT16_MAX, &values[0]) ||
        !parse_long(fields[1], INT16_MIN, INT16_MAX, &values[1]) ||
        !parse_long(fields[2], -ctrl_tables.force_limit_raw, ctrl_tables.force_limit_raw, &values[2])) {
        return false;
    }
    char *end = NULL;
    *force_float_N = strtod(fields[3], &end);
    return end != fields[3] && *end == '\0' && isfinite(*force_float_N);
}

static void golden_file(const char *path)
{
    golden_result_t *r = &results[result_count++];
    memset(r, 0, sizeof *r);
    r->path = path;
    FILE *f = fopen(path, "r");
    if (f == NULL) {
        testing_fail(__FILE__, __LINE__, "cannot open %s: %s", path, strerror(errno));
        return;
    }
    char line[MAX_LINE];
    if (fgets(line, sizeof line, f) == NULL || strncmp(line, HEADER, strlen(HEADER)) != 0 ||
        strspn(line + strlen(HEADER), "\r\n") != strlen(line + strlen(HEADER))) {
        testing_fail(__FILE__, __LINE__, "%s: first line must be %s", path, HEADER);
        fclose(f);
        return;
    }
    r->readable = true;
    ctrl_state_t state;
    ctrl_reset(&state);
    long line_no = 1;
    while (fgets(line, sizeof line, f) != NULL) {
        ++line_no;
        long v[3];
        double force_float_N = 0.0;
        if (!parse_row(line, v, &force_float_N)) {
            testing_fail(__FILE__, __LINE__, "%s:%ld: malformed row", path, line_no);
            r->readable = false;
            break;
        }
        const int32_t y[2] = {(int32_t)v[0], (int32_t)v[1]};
        const int32_t u = ctrl_step(&state, &ctrl_tables, y);
        if (u != v[2]) {
            if (r->mismatches++ == 0) {
                testing_fail(__FILE__, __LINE__, "%s:%ld: step %ld: C force %ld, golden %ld", path,
                             line_no, r->steps, (long)u, v[2]);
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
    if (r->steps == 0) {
        testing_fail(__FILE__, __LINE__, "%s: no rows", path);
    }
    CHECK_EQ(r->mismatches, 0);
    if (r->max_error_N > options->float_bound_N) {
        testing_fail(__FILE__, __LINE__, "%s: |fixed - float| %.4f N at step %ld exceeds %.4f N",
                     path, r->max_error_N, r->max_error_step, options->float_bound_N);
    }
    testing_note("%ld steps, %ld mismatches, max |fixed - float| = %.4f N at step %ld (bound %.4f N)",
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
        fprintf(f, "%s{\"file\": \"%s\", \"steps\": %ld, \"bit_exact\": %s, \"max_float_error_N\": %.6g}",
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
