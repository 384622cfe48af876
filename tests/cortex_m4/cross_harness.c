/* Golden-sequence harness of the cross-test: one source, built for the host and for the emulated
 * Cortex-M4 (QEMU mps2-an386), linked against the same control core.
 *
 * usage: cross-harness OUT.txt GOLDEN.csv...
 *
 * Every GOLDEN.csv (read by tests/firmware/golden_csv.c) is fed, row by row and in lock-step, to
 * three independent instances:
 *   1. ctrl_step() on the raw sensor counts (the bit-exact fixed-point step alone);
 *   2. an ECU in triggered mode: a SensorFrame built from the row goes to ecu_on_frame(), so E2E,
 *      the codec and the supervisor run too;
 *   3. an ECU in periodic mode: the frame is queued in the mock CAN receiver and ecu_on_tick() runs.
 * The host tests' mock HAL and frame helpers (tests/firmware/mock_hal.c, frames.c) advance the
 * clock by CTRL_SAMPLE_PERIOD_US per row and record the frames each ECU sends. OUT.txt gets one
 * line per row (the force and every frame sent, in hex) so the host and the target outputs can be
 * compared byte for byte; the console gets one `ok`/`FAIL` line per check and a final
 * `N passed, N failed`. Exit status: 0 all passed, 1 a check failed, 2 bad input (OUT.txt is then
 * removed, not left half written). */
#include <stdbool.h>
#include <stddef.h>
#include <stdint.h>

#include "controller.h"
#include "controller_schedule.h"
#include "controller_tables.h"
#include "cross_io.h"
#include "ecu.h"
#include "frames.h"
#include "golden_csv.h"
#include "hal.h"
#include "mock_hal.h"
#include "suspension.h"

enum { IO_CHUNK = 4096 };

/* Triggered mode's bus-silence watchdog; the harness never goes silent, any value >= 1 period. */
#define SILENCE_TIMEOUT_PERIODS 3u

/* ---- text output without stdio (the target image has no libc I/O) ------------------------- */

typedef struct {
    int32_t handle;
    size_t len;
    bool failed;
    char buf[IO_CHUNK];
} writer_t;

static void flush(writer_t *w)
{
    if (w->len > 0u && io_write(w->handle, w->buf, w->len) != 0) {
        w->failed = true;
    }
    w->len = 0u;
}

static void put_char(writer_t *w, char c)
{
    if (w->len == sizeof w->buf) {
        flush(w);
    }
    w->buf[w->len++] = c;
}

static void put_str(writer_t *w, const char *s)
{
    while (*s != '\0') {
        put_char(w, *s++);
    }
}

static void put_int(writer_t *w, int64_t value)
{
    char digits[20];
    unsigned n = 0;
    uint64_t magnitude = value < 0 ? 0u - (uint64_t)value : (uint64_t)value;
    if (value < 0) {
        put_char(w, '-');
    }
    do {
        digits[n++] = (char)('0' + (int)(magnitude % 10u));
        magnitude /= 10u;
    } while (magnitude != 0u);
    while (n > 0u) {
        put_char(w, digits[--n]);
    }
}

static void put_hex(writer_t *w, uint32_t value, unsigned nibbles)
{
    static const char hex[] = "0123456789abcdef";
    while (nibbles > 0u) {
        --nibbles;
        put_char(w, hex[(value >> (4u * nibbles)) & 0xFu]);
    }
}

/* The frames sent since mock_tx_clear(), as ` ID#DATA` (can-utils' candump -L notation). */
static void put_sent_frames(writer_t *w)
{
    for (size_t i = 0; i < mock_tx_count(); ++i) {
        const hal_can_frame_t *frame = mock_tx(i);
        put_char(w, ' ');
        put_hex(w, frame->id, 3u);
        put_char(w, '#');
        for (unsigned b = 0; b < frame->len && b < 8u; ++b) {
            put_hex(w, frame->data[b], 2u);
        }
    }
}

/* The console: messages are assembled here and written a line at a time. */
static writer_t console_line;

static void console_flush(void)
{
    flush(&console_line);
}

/* ---- CSV input (tests/firmware/golden_csv.c, over cross_io) ------------------------------- */

static int32_t read_handle(void *source, char *buf, size_t cap)
{
    return io_read(*(const int32_t *)source, buf, cap);
}

static void report_bad_input(const char *path, const golden_csv_t *csv)
{
    put_str(&console_line, "error: ");
    put_str(&console_line, path);
    put_char(&console_line, ':');
    put_int(&console_line, (int64_t)csv->line_no);
    put_str(&console_line, ": ");
    put_str(&console_line, csv->error);
    put_str(&console_line, "\n");
    console_flush();
}

/* ---- the checks ----------------------------------------------------------------------------- */

typedef struct {
    unsigned passed;
    unsigned failed;
} tally_t;

/* First disagreement of one check over a file (row 0 is the first data row). */
typedef struct {
    const char *what;
    unsigned mismatches;
    unsigned first_row;
    int64_t got;
    int64_t expected;
} check_t;

static void check_row(check_t *c, unsigned row, int64_t got, int64_t expected)
{
    if (got != expected) {
        if (c->mismatches == 0u) {
            c->first_row = row;
            c->got = got;
            c->expected = expected;
        }
        ++c->mismatches;
    }
}

/* skip_reason: the check does not apply to this file (printed, counted neither way). */
static void report(tally_t *t, const char *file, const check_t *c, unsigned rows,
                   const char *skip_reason)
{
    if (skip_reason != 0) {
        put_str(&console_line, "skip ");
        put_str(&console_line, file);
        put_str(&console_line, ": ");
        put_str(&console_line, c->what);
        put_str(&console_line, " (");
        put_str(&console_line, skip_reason);
        put_str(&console_line, ")\n");
        console_flush();
        return;
    }
    put_str(&console_line, c->mismatches == 0u ? "ok   " : "FAIL ");
    put_str(&console_line, file);
    put_str(&console_line, ": ");
    put_str(&console_line, c->what);
    put_str(&console_line, " (");
    put_int(&console_line, rows);
    put_str(&console_line, " rows");
    if (c->mismatches != 0u) {
        put_str(&console_line, "; ");
        put_int(&console_line, c->mismatches);
        put_str(&console_line, " differ, first at row ");
        put_int(&console_line, c->first_row);
        put_str(&console_line, ": got ");
        put_int(&console_line, c->got);
        put_str(&console_line, ", expected ");
        put_int(&console_line, c->expected);
    }
    put_str(&console_line, ")\n");
    console_flush();
    if (c->mismatches == 0u) {
        ++t->passed;
    } else {
        ++t->failed;
    }
}

/* The force an ECU answered with in this period: the Force signal of its one ForceCmd, which must
 * carry a good CRC and echo the sensor counter; anything else (no command, two commands, a bad
 * CRC or echo) is reported as INT32_MIN, which can never match a real force. */
static int64_t commanded_force(uint8_t sensor_counter)
{
    int64_t force = INT32_MIN;
    unsigned commands = 0;
    for (size_t i = 0; i < mock_tx_count(); ++i) {
        force_cmd_t cmd;
        if (decode_force(mock_tx(i), &cmd)) {
            ++commands;
            if (cmd.crc_ok && cmd.echo == sensor_counter) {
                force = cmd.force;
            }
        }
    }
    return commands == 1u ? force : INT32_MIN;
}

/* A file whose name starts with "schedule_" (codegen.verify.golden.SCHEDULE_PREFIX) is the load
 * schedule's sequence: stepped through sched_step(), the ECUs run ctrl_schedule. */
static bool is_schedule_file(const char *path)
{
    static const char prefix[] = "schedule_";
    const char *base = path;
    for (const char *p = path; *p != '\0'; ++p) {
        if (*p == '/') {
            base = p + 1;
        }
    }
    for (size_t i = 0; i + 1u < sizeof prefix; ++i) {
        if (base[i] != prefix[i]) {
            return false;
        }
    }
    return true;
}

/* Runs one golden file; returns 2 on bad input (nothing more is checked), else 0. */
static int run_file(const char *path, writer_t *out, tally_t *tally)
{
    static golden_csv_t csv;
    static ecu_t triggered;
    static ecu_t periodic;
    static sched_state_t sched;
    const bool scheduled = is_schedule_file(path);
    ctrl_state_t state;
    golden_csv_row_t row;
    check_t vs_golden = {"ctrl_step force equals the golden force_raw", 0u, 0u, 0, 0};
    check_t vs_triggered = {"triggered ecu_on_frame ForceCmd equals ctrl_step", 0u, 0u, 0, 0};
    check_t vs_periodic = {"periodic ecu_on_tick ForceCmd equals ctrl_step", 0u, 0u, 0, 0};
    unsigned rows = 0;
    unsigned out_of_range = 0;
    int status = 0;

    int32_t handle = io_open(path, 0);
    if (handle < 0) {
        put_str(&console_line, "error: cannot open golden file ");
        put_str(&console_line, path);
        put_str(&console_line, "\n");
        console_flush();
        return 2;
    }
    if (!golden_csv_open(&csv, read_handle, &handle)) {
        report_bad_input(path, &csv);
        io_close(handle);
        return 2;
    }

    static const ecu_config_t triggered_config = {ECU_TRIGGERED, CTRL_SAMPLE_PERIOD_US,
                                                  SILENCE_TIMEOUT_PERIODS * CTRL_SAMPLE_PERIOD_US};
    static const ecu_config_t periodic_config = {ECU_PERIODIC, CTRL_SAMPLE_PERIOD_US,
                                                 SILENCE_TIMEOUT_PERIODS * CTRL_SAMPLE_PERIOD_US};
    mock_hal_reset();
    ctrl_reset(&state);
    sched_start(&sched, &ctrl_schedule);
    if (!ecu_init(&triggered, &ctrl_tables, &triggered_config) ||
        !ecu_init(&periodic, &ctrl_tables, &periodic_config) ||
        (scheduled && (!ecu_use_schedule(&triggered, &ctrl_schedule) ||
                       !ecu_use_schedule(&periodic, &ctrl_schedule)))) {
        put_str(&console_line, "error: ecu_init rejected the generated tables or the config\n");
        console_flush();
        io_close(handle);
        return 2;
    }

    for (;;) {
        const golden_csv_status_t got = golden_csv_next(&csv, &row);
        if (got == GOLDEN_CSV_END) {
            break;
        }
        if (got == GOLDEN_CSV_ERROR) {
            report_bad_input(path, &csv);
            status = 2;
            break;
        }
        const int16_t defl = row.defl_raw;
        const int16_t acc = row.acc_raw;

        const int32_t y[CTRL_NY] = {defl, acc};
        const int32_t force =
            scheduled ? sched_step(&sched, &ctrl_schedule, y) : ctrl_step(&state, &ctrl_tables, y);
        const uint8_t counter = (uint8_t)(rows % E2E_COUNTER_MODULUS);
        const hal_can_frame_t frame = sensor_frame(counter, defl, acc);
        mock_advance(CTRL_SAMPLE_PERIOD_US);

        put_int(out, rows);
        put_char(out, ' ');
        put_int(out, force);
        put_str(out, " T");
        mock_tx_clear();
        ecu_on_frame(&triggered, &frame);
        put_sent_frames(out);
        check_row(&vs_triggered, rows, commanded_force(counter), force);

        put_str(out, " P");
        mock_tx_clear();
        (void)mock_rx_push(&frame);
        ecu_on_tick(&periodic);
        put_sent_frames(out);
        check_row(&vs_periodic, rows, commanded_force(counter), force);
        put_char(out, '\n');

        if (!suspension_sensor_frame_susp_defl_is_in_range(defl) ||
            !suspension_sensor_frame_body_acc_is_in_range(acc)) {
            ++out_of_range;
        }
        check_row(&vs_golden, rows, force, row.force_raw);
        ++rows;
    }
    io_close(handle);
    if (status == 0 && rows == 0u) {
        put_str(&console_line, "error: ");
        put_str(&console_line, path);
        put_str(&console_line, ": no data rows\n");
        console_flush();
        status = 2;
    }
    if (status == 0) {
        /* A sample outside the DBC range is rejected by the ECU by design (fail-safe ramp, then
         * recovery with a controller reset), so its forces then follow the supervisor, not the
         * bare step; the host/target comparison still covers those rows bit for bit. */
        const char *skip = out_of_range > 0u ? "signals outside the DBC range: supervisor path" : 0;
        report(tally, path, &vs_golden, rows, 0);
        report(tally, path, &vs_triggered, rows, skip);
        report(tally, path, &vs_periodic, rows, skip);
    }
    return status;
}

int harness_main(int argc, char **argv)
{
    static writer_t out;
    tally_t tally = {0u, 0u};
    int status = 0;

    console_line.handle = io_console();
    if (argc < 3) {
        put_str(&console_line, "usage: cross-harness OUT.txt GOLDEN.csv...\n");
        console_flush();
        return 2;
    }
    out.handle = io_open(argv[1], 1);
    out.len = 0u;
    out.failed = false;
    if (out.handle < 0) {
        put_str(&console_line, "error: cannot create output file ");
        put_str(&console_line, argv[1]);
        put_str(&console_line, "\n");
        console_flush();
        return 2;
    }
    for (int i = 2; i < argc && status == 0; ++i) {
        put_str(&out, "# ");
        put_str(&out, argv[i]);
        put_char(&out, '\n');
        status = run_file(argv[i], &out, &tally);
    }
    flush(&out);
    io_close(out.handle);
    if (out.failed || status != 0) {
        io_remove(argv[1]);
    }
    if (out.failed) {
        put_str(&console_line, "error: writing the output file ");
        put_str(&console_line, argv[1]);
        put_str(&console_line, " failed\n");
        console_flush();
        return 2;
    }
    if (status != 0) {
        return status;
    }
    put_int(&console_line, tally.passed);
    put_str(&console_line, " passed, ");
    put_int(&console_line, tally.failed);
    put_str(&console_line, " failed\n");
    console_flush();
    return tally.failed == 0u ? 0 : 1;
}
