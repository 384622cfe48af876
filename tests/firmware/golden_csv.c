#include "golden_csv.h"

/* Parsed magnitudes stop growing past this bound, far beyond any int32 field. */
#define FIELD_MAGNITUDE_CAP ((int64_t)1 << 40)

/* One line without its terminator into csv->line. 1: a line, 0: end of file, -1: read error or
 * a line too long (csv->error set). */
static int read_line(golden_csv_t *csv)
{
    size_t n = 0u;
    bool any = false;
    for (;;) {
        if (csv->pos == csv->len) {
            const int32_t got = csv->read(csv->source, csv->buf, sizeof csv->buf);
            if (got < 0) {
                csv->error = "read error";
                return -1;
            }
            if (got == 0) {
                break;
            }
            csv->len = (size_t)got;
            csv->pos = 0u;
        }
        const char c = csv->buf[csv->pos++];
        if (!any) {
            any = true;
            ++csv->line_no;
        }
        if (c == '\n') {
            break;
        }
        if (c == '\r') {
            continue;
        }
        if (n == GOLDEN_CSV_LINE_CAP - 1u) {
            csv->error = "line longer than 127 characters";
            return -1;
        }
        csv->line[n++] = c;
    }
    csv->line[n] = '\0';
    return any ? 1 : 0;
}

static bool is_digit(char c)
{
    return c >= '0' && c <= '9';
}

/* A decimal integer in [lo, hi] ending at ',' or at the end of the line; the cursor moves past
 * the comma. */
static bool parse_int(const char **cursor, int64_t lo, int64_t hi, int64_t *out)
{
    const char *p = *cursor;
    const bool negative = *p == '-';
    int64_t value = 0;
    if (negative || *p == '+') {
        ++p;
    }
    if (!is_digit(*p)) {
        return false;
    }
    while (is_digit(*p)) {
        value = value * 10 + (*p - '0');
        if (value > FIELD_MAGNITUDE_CAP) {
            return false;
        }
        ++p;
    }
    if (*p != ',' && *p != '\0') {
        return false;
    }
    value = negative ? -value : value;
    if (value < lo || value > hi) {
        return false;
    }
    *cursor = *p == ',' ? p + 1 : p;
    *out = value;
    return true;
}

/* [+-]digits[.digits][(e|E)[+-]digits] with at least one mantissa digit, up to the end of the
 * line (strtod's decimal form without hex, inf or nan). */
static bool is_decimal(const char *p)
{
    bool digits = false;
    if (*p == '-' || *p == '+') {
        ++p;
    }
    for (; is_digit(*p); ++p) {
        digits = true;
    }
    if (*p == '.') {
        for (++p; is_digit(*p); ++p) {
            digits = true;
        }
    }
    if (digits && (*p == 'e' || *p == 'E')) {
        ++p;
        if (*p == '-' || *p == '+') {
            ++p;
        }
        if (!is_digit(*p)) {
            return false;
        }
        while (is_digit(*p)) {
            ++p;
        }
    }
    return digits && *p == '\0';
}

static bool has_comma(const char *p)
{
    while (*p != '\0' && *p != ',') {
        ++p;
    }
    return *p == ',';
}

static bool is_header(const char *line)
{
    const char *expected = GOLDEN_CSV_HEADER;
    while (*expected != '\0' && *line == *expected) {
        ++line;
        ++expected;
    }
    return *expected == '\0' && *line == '\0';
}

bool golden_csv_open(golden_csv_t *csv, golden_csv_read_fn read, void *source)
{
    csv->read = read;
    csv->source = source;
    csv->pos = csv->len = 0u;
    csv->line_no = 0u;
    csv->error = NULL;
    const int got = read_line(csv);
    if (got == 0 || (got == 1 && !is_header(csv->line))) {
        csv->line_no = 1u;
        csv->error = "header must be " GOLDEN_CSV_HEADER;
    }
    return csv->error == NULL;
}

golden_csv_status_t golden_csv_next(golden_csv_t *csv, golden_csv_row_t *row)
{
    const int got = read_line(csv);
    if (got <= 0) {
        return got == 0 ? GOLDEN_CSV_END : GOLDEN_CSV_ERROR;
    }
    const char *cursor = csv->line;
    int64_t defl = 0;
    int64_t acc = 0;
    int64_t force = 0;
    if (!parse_int(&cursor, INT16_MIN, INT16_MAX, &defl)) {
        csv->error = "defl_raw is not an int16";
    } else if (!parse_int(&cursor, INT16_MIN, INT16_MAX, &acc)) {
        csv->error = "acc_raw is not an int16";
    } else if (!parse_int(&cursor, INT32_MIN, INT32_MAX, &force)) {
        csv->error = "force_raw is not an int32";
    } else if (cursor[-1] != ',') { /* force_raw ended the line */
        csv->error = "force_float_N is missing";
    } else if (has_comma(cursor)) {
        csv->error = "more than 4 fields";
    } else if (!is_decimal(cursor)) {
        csv->error = "force_float_N is not a decimal number";
    }
    if (csv->error != NULL) {
        return GOLDEN_CSV_ERROR;
    }
    row->defl_raw = (int16_t)defl;
    row->acc_raw = (int16_t)acc;
    row->force_raw = (int32_t)force;
    row->force_float_N = cursor;
    return GOLDEN_CSV_ROW;
}
