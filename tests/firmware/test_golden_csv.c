/* The golden CSV reader (golden_csv.c) on in-memory files, read in chunks of 1, 3 and 4096 bytes
 * so that lines cross chunk boundaries: rows, line endings, and every error with its line. */
#include <string.h>

#include "golden_csv.h"
#include "testing.h"

typedef struct {
    const char *text;
    size_t pos;
    size_t chunk;
    bool fail; /* report a read error once the text is used up */
} memory_source_t;

static int32_t read_memory(void *source, char *buf, size_t cap)
{
    memory_source_t *m = source;
    const size_t left = strlen(m->text) - m->pos;
    if (left == 0u && m->fail) {
        return -1;
    }
    size_t n = left < m->chunk ? left : m->chunk;
    n = n < cap ? n : cap;
    memcpy(buf, m->text + m->pos, n);
    m->pos += n;
    return (int32_t)n;
}

static golden_csv_t csv;
static const size_t chunks[] = {1u, 3u, GOLDEN_CSV_CHUNK};

#define HEADER GOLDEN_CSV_HEADER "\n"

static void test_rows_in_every_chunking(void)
{
    for (size_t c = 0; c < sizeof chunks / sizeof chunks[0]; ++c) {
        memory_source_t m = {GOLDEN_CSV_HEADER
                             "\r\n1000,0,31,3.050631\r\n"
                             "-32768,32767,-2147483648,-1.5e-3\n+7,-0,2147483647,.5",
                             0u, chunks[c], false};
        golden_csv_row_t row;
        CHECK(golden_csv_open(&csv, read_memory, &m));
        CHECK_EQ(golden_csv_next(&csv, &row), GOLDEN_CSV_ROW);
        CHECK_EQ(row.defl_raw, 1000);
        CHECK_EQ(row.acc_raw, 0);
        CHECK_EQ(row.force_raw, 31);
        CHECK(strcmp(row.force_float_N, "3.050631") == 0);
        CHECK_EQ(golden_csv_next(&csv, &row), GOLDEN_CSV_ROW);
        CHECK_EQ(row.defl_raw, INT16_MIN);
        CHECK_EQ(row.acc_raw, INT16_MAX);
        CHECK_EQ(row.force_raw, INT32_MIN);
        CHECK(strcmp(row.force_float_N, "-1.5e-3") == 0);
        CHECK_EQ(golden_csv_next(&csv, &row), GOLDEN_CSV_ROW);
        CHECK_EQ(row.defl_raw, 7);
        CHECK_EQ(row.force_raw, INT32_MAX);
        CHECK(strcmp(row.force_float_N, ".5") == 0);
        CHECK_EQ(csv.line_no, 4);
        CHECK_EQ(golden_csv_next(&csv, &row), GOLDEN_CSV_END);
        CHECK(csv.error == NULL);
    }
}

static void expect_header_error(const char *text)
{
    memory_source_t m = {text, 0u, 3u, false};
    CHECK(!golden_csv_open(&csv, read_memory, &m));
    CHECK_EQ(csv.line_no, 1);
    CHECK(csv.error != NULL && strstr(csv.error, "header must be " GOLDEN_CSV_HEADER) != NULL);
}

static void test_header_must_match_exactly(void)
{
    expect_header_error("");
    expect_header_error("defl_raw,acc_raw,force_raw\n1,2,3\n");
    expect_header_error(GOLDEN_CSV_HEADER ",extra\n");
    expect_header_error(" " GOLDEN_CSV_HEADER "\n");
}

/* The row after a good first row is bad: the error names the field, on line 3. */
static void expect_row_error(const char *bad_row, const char *message)
{
    char text[512];
    memcpy(text, HEADER "0,0,0,0\n", sizeof HEADER "0,0,0,0\n");
    strncat(text, bad_row, sizeof text - strlen(text) - 1u);
    for (size_t c = 0; c < sizeof chunks / sizeof chunks[0]; ++c) {
        memory_source_t m = {text, 0u, chunks[c], false};
        golden_csv_row_t row;
        CHECK(golden_csv_open(&csv, read_memory, &m));
        CHECK_EQ(golden_csv_next(&csv, &row), GOLDEN_CSV_ROW);
        CHECK_EQ(golden_csv_next(&csv, &row), GOLDEN_CSV_ERROR);
        CHECK_EQ(csv.line_no, 3);
        if (csv.error == NULL || strcmp(csv.error, message) != 0) {
            testing_fail(__FILE__, __LINE__, "row '%s': error '%s', want '%s'", bad_row,
                         csv.error == NULL ? "(none)" : csv.error, message);
        }
    }
}

static void test_bad_rows_name_the_field(void)
{
    expect_row_error("32768,0,0,0\n", "defl_raw is not an int16");
    expect_row_error("\n", "defl_raw is not an int16");
    expect_row_error("1.5,0,0,0\n", "defl_raw is not an int16");
    expect_row_error("1,x,0,0\n", "acc_raw is not an int16");
    expect_row_error("1,-32769,0,0\n", "acc_raw is not an int16");
    expect_row_error("1,2\n", "force_raw is not an int32");
    expect_row_error("1,2,2147483648,0\n", "force_raw is not an int32");
    expect_row_error("1,2,99999999999999999999,0\n", "force_raw is not an int32");
    expect_row_error("1,2,3\n", "force_float_N is missing");
    expect_row_error("1,2,3,\n", "force_float_N is not a decimal number");
    expect_row_error("1,2,3,abc\n", "force_float_N is not a decimal number");
    expect_row_error("1,2,3,1e\n", "force_float_N is not a decimal number");
    expect_row_error("1,2,3,nan\n", "force_float_N is not a decimal number");
    expect_row_error("1,2,3,0x10\n", "force_float_N is not a decimal number");
    expect_row_error("1,2,3,4,5\n", "more than 4 fields");
}

static void test_long_lines_and_read_errors(void)
{
    char text[256];
    memcpy(text, HEADER "1,2,3,", sizeof HEADER "1,2,3,");
    const size_t used = strlen(text);
    memset(text + used, '1', sizeof text - used - 2u);
    text[sizeof text - 2u] = '\n';
    text[sizeof text - 1u] = '\0';
    memory_source_t m = {text, 0u, 7u, false};
    golden_csv_row_t row;
    CHECK(golden_csv_open(&csv, read_memory, &m));
    CHECK_EQ(golden_csv_next(&csv, &row), GOLDEN_CSV_ERROR);
    CHECK(csv.error != NULL && strstr(csv.error, "longer than 127") != NULL);
    CHECK_EQ(csv.line_no, 2);

    memory_source_t failing = {HEADER "1,2,3,4\n", 0u, 5u, true};
    CHECK(golden_csv_open(&csv, read_memory, &failing));
    CHECK_EQ(golden_csv_next(&csv, &row), GOLDEN_CSV_ROW);
    CHECK_EQ(golden_csv_next(&csv, &row), GOLDEN_CSV_ERROR);
    CHECK(csv.error != NULL && strcmp(csv.error, "read error") == 0);
}

void run_golden_csv_tests(void)
{
    RUN(test_rows_in_every_chunking);
    RUN(test_header_must_match_exactly);
    RUN(test_bad_rows_name_the_field);
    RUN(test_long_lines_and_read_errors);
}
