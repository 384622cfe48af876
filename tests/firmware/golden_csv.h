/* The one reader of the golden-vector CSV files codegen writes (codegen/verify/golden.py): the
 * header line `defl_raw,acc_raw,force_raw,force_float_N`, then one row per control step from
 * x = 0. Used by the golden runner of the unit tests (golden.c, over stdio, host and target) and
 * by the cross-test harness (tests/cortex_m4/cross_harness.c, over semihosting without stdio):
 * the reader does no I/O and calls no libc function, the caller hands it a read function. */
#ifndef GOLDEN_CSV_H
#define GOLDEN_CSV_H

#include <stdbool.h>
#include <stddef.h>
#include <stdint.h>

#define GOLDEN_CSV_HEADER "defl_raw,acc_raw,force_raw,force_float_N"

enum { GOLDEN_CSV_LINE_CAP = 128, GOLDEN_CSV_CHUNK = 4096 };

/* Reads at most cap bytes into buf; returns how many, 0 at the end of the file, < 0 on error. */
typedef int32_t (*golden_csv_read_fn)(void *source, char *buf, size_t cap);

typedef struct {
    int16_t defl_raw;  /* SensorFrame.SuspDefl counts */
    int16_t acc_raw;   /* SensorFrame.BodyAcc counts */
    int32_t force_raw; /* the Python fixed-point model's force, ForceCmd.Force counts */
    /* The float design's force in N as the file spells it (a decimal number, syntax checked);
     * points into the reader, valid until the next golden_csv_next(). */
    const char *force_float_N;
} golden_csv_row_t;

typedef enum { GOLDEN_CSV_ROW, GOLDEN_CSV_END, GOLDEN_CSV_ERROR } golden_csv_status_t;

typedef struct {
    golden_csv_read_fn read;
    void *source;
    size_t pos;
    size_t len;
    unsigned long line_no; /* of the line read last; the header is line 1 */
    const char *error;     /* what is wrong with line line_no after a failure, else NULL */
    char line[GOLDEN_CSV_LINE_CAP];
    char buf[GOLDEN_CSV_CHUNK];
} golden_csv_t;

/* Starts reading from source and checks the header; false (error set) when it is not exactly
 * GOLDEN_CSV_HEADER (a CR before the LF is accepted on every line). */
bool golden_csv_open(golden_csv_t *csv, golden_csv_read_fn read, void *source);

/* The next row: GOLDEN_CSV_ROW and *row filled, GOLDEN_CSV_END after the last line, or
 * GOLDEN_CSV_ERROR with csv->error naming the field at fault in line csv->line_no (a read
 * error, a line of GOLDEN_CSV_LINE_CAP characters or more, a missing, extra or out-of-range
 * field: defl_raw and acc_raw int16, force_raw int32, force_float_N decimal). */
golden_csv_status_t golden_csv_next(golden_csv_t *csv, golden_csv_row_t *row);

#endif
