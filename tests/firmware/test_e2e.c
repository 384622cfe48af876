/* Crc_CalculateCRC8 against the AUTOSAR CRC specification's check values and the bitwise
 * definition, the frame CRC against frames computed by the independent autosar-e2e package, and
 * every E2E_P01Check status (the full random cross-check against Python is tests/hil/test_e2e.py). */
#include <string.h>

#include "e2e.h"
#include "frames.h"
#include "testing.h"

#define SENSOR_ID 0x100u

static void test_crc8_known_values(void)
{
    static const struct {
        uint8_t data[9];
        size_t len;
        uint8_t crc;
    } vectors[] = {
        {{0x00, 0x00, 0x00, 0x00}, 4, 0x59},
        {{0xF2, 0x01, 0x83}, 3, 0x37},
        {{0x0F, 0xAA, 0x00, 0x55}, 4, 0x79},
        {{0x00, 0xFF, 0x55, 0x11}, 4, 0xB8},
        {{0x33, 0x22, 0x55, 0xAA, 0xBB, 0xCC, 0xDD, 0xEE, 0xFF}, 9, 0xCB},
        {{0x92, 0x6B, 0x55}, 3, 0x8C},
        {{0xFF, 0xFF, 0xFF, 0xFF}, 4, 0x74},
        {{'1', '2', '3', '4', '5', '6', '7', '8', '9'}, 9, 0x4B},
    };
    for (size_t i = 0; i < sizeof vectors / sizeof vectors[0]; ++i) {
        const uint8_t *d = vectors[i].data;
        const size_t n = vectors[i].len;
        CHECK_EQ(e2e_crc8(d, n, 0, true), vectors[i].crc);
        /* a later call continues from the previous result */
        CHECK_EQ(e2e_crc8(d + 1, n - 1, e2e_crc8(d, 1, 0, true), false), vectors[i].crc);
    }
}

/* Every table entry against the bit-by-bit definition (a one-byte CRC from register 0). */
static void test_crc8_matches_bitwise_definition(void)
{
    for (unsigned b = 0; b < 256u; ++b) {
        unsigned reg = b;
        for (unsigned bit = 0; bit < 8u; ++bit) {
            reg = (reg & 0x80u) ? ((reg << 1) ^ 0x1Du) & 0xFFu : (reg << 1) & 0xFFu;
        }
        const uint8_t byte = (uint8_t)b;
        CHECK_EQ(e2e_crc8(&byte, 1, 0xFFu, false), reg ^ 0xFFu);
    }
}

static void test_frame_crc_covers_id_and_bytes_1_to_7(void)
{
    /* SensorFrame counter 3, SuspDefl 1234, BodyAcc -567: bytes from the autosar-e2e package */
    static const uint8_t expected[8] = {0xc8, 0x03, 0xd2, 0x04, 0xc9, 0xfd, 0x00, 0x00};
    uint8_t data[8] = {0x00, 0x00, 0xd2, 0x04, 0xc9, 0xfd, 0x00, 0x00};
    e2e_sender_t tx = {3};
    e2e_protect(&tx, SENSOR_ID, data);
    CHECK(memcmp(data, expected, 8) == 0);
    CHECK_EQ(tx.counter, 4);
    const uint8_t crc = e2e_frame_crc(SENSOR_ID, data);
    data[0] ^= 0x55u; /* byte 0 is not covered */
    CHECK_EQ(e2e_frame_crc(SENSOR_ID, data), crc);
    CHECK(e2e_frame_crc(0x200u, data) != crc);                         /* the data ID is */
    CHECK(e2e_frame_crc(0x500u, data) != e2e_frame_crc(0x400u, data)); /* both ID bytes are */
    static const uint8_t zeros[8] = {0};
    CHECK_EQ(e2e_frame_crc(0x123u, zeros), 0xCC); /* the package's own example */
}

static void test_sender_counter_wraps_and_keeps_high_nibble(void)
{
    e2e_sender_t tx;
    e2e_sender_reset(&tx);
    for (unsigned k = 0; k < 40u; ++k) {
        uint8_t data[8] = {0, 0x90, 1, 2, 3, 4, 5, 6};
        e2e_protect(&tx, 0x200u, data);
        CHECK_EQ(data[1] & 0x0Fu, k % 15u);
        CHECK_EQ(data[1] >> 4, 0x9);
        CHECK_EQ(data[0], e2e_frame_crc(0x200u, data));
    }
}

static e2e_status_t check_counter(e2e_receiver_t *rx, uint8_t counter)
{
    const hal_can_frame_t f = sensor_frame(counter, 100, -100);
    return e2e_check(rx, SENSOR_ID, f.data, f.len);
}

static void start(e2e_receiver_t *rx, uint8_t max_delta_init, uint8_t max_no_new, uint8_t sync)
{
    const e2e_config_t config = {max_delta_init, max_no_new, sync};
    e2e_receiver_init(rx, &config);
}

static void test_receiver_statuses(void)
{
    e2e_receiver_t rx;
    start(&rx, 2, 14, 1);
    CHECK_EQ(check_counter(&rx, 7), E2E_INITIAL);
    CHECK_EQ(check_counter(&rx, 8), E2E_OK);
    CHECK_EQ(check_counter(&rx, 8), E2E_REPEATED);
    CHECK_EQ(check_counter(&rx, 9), E2E_OK);
    CHECK_EQ(check_counter(&rx, 11), E2E_OK_SOME_LOST);
    CHECK_EQ(rx.lost, 1);
    CHECK_EQ(check_counter(&rx, 14), E2E_OK_SOME_LOST);
    CHECK_EQ(rx.lost, 2);
    CHECK_EQ(check_counter(&rx, 0), E2E_OK); /* 14 -> 0 wraps */
    CHECK_EQ(rx.lost, 0);
    CHECK_EQ(check_counter(&rx, 4), E2E_WRONG_SEQUENCE); /* delta 4 > MaxDeltaCounter 3 */
    CHECK_EQ(check_counter(&rx, 5), E2E_SYNC);           /* re-based on 4 */
    CHECK_EQ(check_counter(&rx, 6), E2E_OK);
    CHECK_EQ(check_counter(&rx, 5), E2E_WRONG_SEQUENCE); /* delta 14: an old frame */
    CHECK_EQ(check_counter(&rx, 15), E2E_WRONG_CRC);     /* never sent */
    CHECK_EQ(check_counter(&rx, 6), E2E_SYNC);           /* 15 did not move the reference */
    CHECK_EQ(e2e_check_no_data(&rx), E2E_NO_NEW_DATA);
    CHECK_EQ(e2e_check_no_data(&rx), E2E_NO_NEW_DATA);
    CHECK_EQ(check_counter(&rx, 11), E2E_OK_SOME_LOST); /* two empty calls: delta 5 <= 5 */
    CHECK_EQ(rx.lost, 4);
}

static void test_max_delta_counter_grows_per_call(void)
{
    e2e_receiver_t rx;
    start(&rx, 1, 14, 0); /* SWS example: after 1, the next may be 2 or 3, not 4 */
    CHECK_EQ(check_counter(&rx, 1), E2E_INITIAL);
    CHECK_EQ(check_counter(&rx, 3), E2E_OK_SOME_LOST);
    CHECK_EQ(check_counter(&rx, 6), E2E_WRONG_SEQUENCE);
    CHECK_EQ(rx.last_valid_counter, 3);                /* no SYNC phase: the reference stays */
    CHECK_EQ(check_counter(&rx, 6), E2E_OK_SOME_LOST); /* one more call: 3 <= 3 */
    for (unsigned k = 0; k < 20u; ++k) {
        (void)e2e_check_no_data(&rx);
    }
    CHECK_EQ(rx.max_delta_counter, E2E_MAX_COUNTER);
    CHECK_EQ(check_counter(&rx, 5), E2E_OK_SOME_LOST); /* delta 14 */
}

static void test_sync_after_long_no_new_data(void)
{
    e2e_receiver_t rx;
    start(&rx, 1, 2, 2);
    CHECK_EQ(check_counter(&rx, 0), E2E_INITIAL);
    for (unsigned k = 0; k < 3u; ++k) {
        CHECK_EQ(e2e_check_no_data(&rx), E2E_NO_NEW_DATA);
    }
    CHECK_EQ(check_counter(&rx, 1), E2E_SYNC);
    CHECK_EQ(check_counter(&rx, 2), E2E_SYNC);
    CHECK_EQ(check_counter(&rx, 3), E2E_OK);
    const e2e_config_t big = {200, 200, 200};
    e2e_receiver_init(&rx, &big);
    CHECK_EQ(rx.config.max_delta_counter_init, E2E_MAX_COUNTER);
    CHECK_EQ(rx.config.sync_counter_init, E2E_MAX_COUNTER);
}

static void test_wrong_crc_leaves_receiver_untouched(void)
{
    e2e_receiver_t rx;
    start(&rx, 2, 14, 1);
    hal_can_frame_t f = sensor_frame(2, 100, -100);
    f.data[0] ^= 1u;
    CHECK_EQ(e2e_check(&rx, SENSOR_ID, f.data, f.len), E2E_WRONG_CRC);
    CHECK(rx.wait_for_first_data);
    CHECK_EQ(check_counter(&rx, 2), E2E_INITIAL);
    for (unsigned byte = 0; byte < 8u; ++byte) {
        for (unsigned bit = 0; bit < 8u; ++bit) {
            f = sensor_frame(3, 100, -100);
            f.data[byte] ^= (uint8_t)(1u << bit);
            CHECK_EQ(e2e_check(&rx, SENSOR_ID, f.data, f.len), E2E_WRONG_CRC);
        }
    }
    CHECK_EQ(rx.last_valid_counter, 2);
    f = sensor_frame(3, 100, -100);
    CHECK_EQ(e2e_check(&rx, SENSOR_ID, f.data, 7), E2E_WRONG_CRC);  /* wrong DLC */
    CHECK_EQ(e2e_check(&rx, 0x101u, f.data, f.len), E2E_WRONG_CRC); /* other data ID */
    CHECK_EQ(e2e_check(&rx, SENSOR_ID, f.data, f.len), E2E_OK);
}

static void test_reset_resynchronises(void)
{
    e2e_receiver_t rx;
    start(&rx, 2, 14, 1);
    CHECK_EQ(check_counter(&rx, 0), E2E_INITIAL);
    CHECK_EQ(check_counter(&rx, 1), E2E_OK);
    e2e_receiver_reset(&rx);
    CHECK_EQ(check_counter(&rx, 9), E2E_INITIAL);
    CHECK_EQ(check_counter(&rx, 10), E2E_OK);
    CHECK_EQ(rx.config.max_delta_counter_init, 2); /* the configuration is kept */
}

static void test_usable_statuses(void)
{
    CHECK(e2e_status_usable(E2E_OK));
    CHECK(e2e_status_usable(E2E_OK_SOME_LOST));
    CHECK(e2e_status_usable(E2E_INITIAL));
    CHECK(!e2e_status_usable(E2E_WRONG_SEQUENCE));
    CHECK(!e2e_status_usable(E2E_REPEATED));
    CHECK(!e2e_status_usable(E2E_WRONG_CRC));
    CHECK(!e2e_status_usable(E2E_NO_NEW_DATA));
    CHECK(!e2e_status_usable(E2E_SYNC));
}

void run_e2e_tests(void)
{
    RUN(test_crc8_known_values);
    RUN(test_crc8_matches_bitwise_definition);
    RUN(test_frame_crc_covers_id_and_bytes_1_to_7);
    RUN(test_sender_counter_wraps_and_keeps_high_nibble);
    RUN(test_receiver_statuses);
    RUN(test_max_delta_counter_grows_per_call);
    RUN(test_sync_after_long_no_new_data);
    RUN(test_wrong_crc_leaves_receiver_untouched);
    RUN(test_reset_resynchronises);
    RUN(test_usable_statuses);
}
