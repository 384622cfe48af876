#include "e2e.h"

#define CRC8_INITIAL_VALUE 0xFFu
#define CRC8_XOR_VALUE     0xFFu

/* crc8_table[b] = (b(x) x^8) mod (x^8 + x^4 + x^3 + x^2 + 1): the register after shifting the byte
 * b through it MSB first (polynomial 0x1D). Checked against the bitwise definition in the tests. */
static const uint8_t crc8_table[256] = {
    0x00, 0x1D, 0x3A, 0x27, 0x74, 0x69, 0x4E, 0x53, 0xE8, 0xF5, 0xD2, 0xCF, 0x9C, 0x81, 0xA6, 0xBB,
    0xCD, 0xD0, 0xF7, 0xEA, 0xB9, 0xA4, 0x83, 0x9E, 0x25, 0x38, 0x1F, 0x02, 0x51, 0x4C, 0x6B, 0x76,
    0x87, 0x9A, 0xBD, 0xA0, 0xF3, 0xEE, 0xC9, 0xD4, 0x6F, 0x72, 0x55, 0x48, 0x1B, 0x06, 0x21, 0x3C,
    0x4A, 0x57, 0x70, 0x6D, 0x3E, 0x23, 0x04, 0x19, 0xA2, 0xBF, 0x98, 0x85, 0xD6, 0xCB, 0xEC, 0xF1,
    0x13, 0x0E, 0x29, 0x34, 0x67, 0x7A, 0x5D, 0x40, 0xFB, 0xE6, 0xC1, 0xDC, 0x8F, 0x92, 0xB5, 0xA8,
    0xDE, 0xC3, 0xE4, 0xF9, 0xAA, 0xB7, 0x90, 0x8D, 0x36, 0x2B, 0x0C, 0x11, 0x42, 0x5F, 0x78, 0x65,
    0x94, 0x89, 0xAE, 0xB3, 0xE0, 0xFD, 0xDA, 0xC7, 0x7C, 0x61, 0x46, 0x5B, 0x08, 0x15, 0x32, 0x2F,
    0x59, 0x44, 0x63, 0x7E, 0x2D, 0x30, 0x17, 0x0A, 0xB1, 0xAC, 0x8B, 0x96, 0xC5, 0xD8, 0xFF, 0xE2,
    0x26, 0x3B, 0x1C, 0x01, 0x52, 0x4F, 0x68, 0x75, 0xCE, 0xD3, 0xF4, 0xE9, 0xBA, 0xA7, 0x80, 0x9D,
    0xEB, 0xF6, 0xD1, 0xCC, 0x9F, 0x82, 0xA5, 0xB8, 0x03, 0x1E, 0x39, 0x24, 0x77, 0x6A, 0x4D, 0x50,
    0xA1, 0xBC, 0x9B, 0x86, 0xD5, 0xC8, 0xEF, 0xF2, 0x49, 0x54, 0x73, 0x6E, 0x3D, 0x20, 0x07, 0x1A,
    0x6C, 0x71, 0x56, 0x4B, 0x18, 0x05, 0x22, 0x3F, 0x84, 0x99, 0xBE, 0xA3, 0xF0, 0xED, 0xCA, 0xD7,
    0x35, 0x28, 0x0F, 0x12, 0x41, 0x5C, 0x7B, 0x66, 0xDD, 0xC0, 0xE7, 0xFA, 0xA9, 0xB4, 0x93, 0x8E,
    0xF8, 0xE5, 0xC2, 0xDF, 0x8C, 0x91, 0xB6, 0xAB, 0x10, 0x0D, 0x2A, 0x37, 0x64, 0x79, 0x5E, 0x43,
    0xB2, 0xAF, 0x88, 0x95, 0xC6, 0xDB, 0xFC, 0xE1, 0x5A, 0x47, 0x60, 0x7D, 0x2E, 0x33, 0x14, 0x09,
    0x7F, 0x62, 0x45, 0x58, 0x0B, 0x16, 0x31, 0x2C, 0x97, 0x8A, 0xAD, 0xB0, 0xE3, 0xFE, 0xD9, 0xC4};

uint8_t e2e_crc8(const uint8_t *data, size_t len, uint8_t start_value, bool is_first_call)
{
    uint8_t crc = is_first_call ? CRC8_INITIAL_VALUE : (uint8_t)(start_value ^ CRC8_XOR_VALUE);
    for (size_t i = 0; i < len; ++i) {
        crc = crc8_table[crc ^ data[i]];
    }
    return (uint8_t)(crc ^ CRC8_XOR_VALUE);
}

uint8_t e2e_frame_crc(uint16_t data_id, const uint8_t data[E2E_FRAME_LEN])
{
    const uint8_t id_lo = (uint8_t)(data_id & 0xFFu);
    const uint8_t id_hi = (uint8_t)(data_id >> 8);
    uint8_t crc = e2e_crc8(&id_lo, 1u, CRC8_XOR_VALUE, false);
    crc = e2e_crc8(&id_hi, 1u, crc, false);
    crc = e2e_crc8(&data[1], E2E_FRAME_LEN - 1u, crc, false);
    return (uint8_t)(crc ^ CRC8_XOR_VALUE);
}

void e2e_sender_reset(e2e_sender_t *s)
{
    s->counter = 0;
}

void e2e_protect(e2e_sender_t *s, uint16_t data_id, uint8_t data[E2E_FRAME_LEN])
{
    data[1] = (uint8_t)((data[1] & 0xF0u) | s->counter);
    data[0] = e2e_frame_crc(data_id, data);
    s->counter = (uint8_t)((s->counter + 1u) % E2E_COUNTER_MODULUS);
}

static uint8_t limit_counter(uint8_t v)
{
    return (v > E2E_MAX_COUNTER) ? (uint8_t)E2E_MAX_COUNTER : v;
}

void e2e_receiver_init(e2e_receiver_t *r, const e2e_config_t *config)
{
    r->config.max_delta_counter_init = limit_counter(config->max_delta_counter_init);
    r->config.max_no_new_or_repeated_data = limit_counter(config->max_no_new_or_repeated_data);
    r->config.sync_counter_init = limit_counter(config->sync_counter_init);
    e2e_receiver_reset(r);
}

void e2e_receiver_reset(e2e_receiver_t *r)
{
    r->wait_for_first_data = true;
    r->last_valid_counter = 0;
    r->max_delta_counter = 0;
    r->lost = 0;
    r->no_new_or_repeated = 0;
    r->sync_counter = 0;
}

static void count_up(uint8_t *v)
{
    if (*v < E2E_MAX_COUNTER) {
        ++*v;
    }
}

/* An accepted frame (delta 1 .. MaxDeltaCounter): take its counter; SYNC while the counter has not
 * yet been continuous for SyncCounterInit frames since the last disturbance. */
static e2e_status_t accept(e2e_receiver_t *r, uint8_t counter, uint8_t delta, e2e_status_t ok)
{
    r->max_delta_counter = r->config.max_delta_counter_init;
    r->last_valid_counter = counter;
    r->lost = (uint8_t)(delta - 1u);
    if (r->no_new_or_repeated > r->config.max_no_new_or_repeated_data) {
        r->sync_counter = r->config.sync_counter_init;
    }
    r->no_new_or_repeated = 0;
    if (r->sync_counter > 0u) {
        --r->sync_counter;
        return E2E_SYNC;
    }
    return ok;
}

e2e_status_t e2e_check(e2e_receiver_t *r, uint16_t data_id, const uint8_t *data, uint8_t len)
{
    count_up(&r->max_delta_counter);
    if (len != E2E_FRAME_LEN) {
        return E2E_WRONG_CRC;
    }
    const uint8_t counter = (uint8_t)(data[1] & 0x0Fu);
    if (counter > E2E_MAX_COUNTER || data[0] != e2e_frame_crc(data_id, data)) {
        return E2E_WRONG_CRC;
    }
    if (r->wait_for_first_data) {
        r->wait_for_first_data = false;
        r->max_delta_counter = r->config.max_delta_counter_init;
        r->last_valid_counter = counter;
        return E2E_INITIAL;
    }
    const uint8_t delta = (counter >= r->last_valid_counter)
                              ? (uint8_t)(counter - r->last_valid_counter)
                              : (uint8_t)(E2E_COUNTER_MODULUS + counter - r->last_valid_counter);
    if (delta == 0u) {
        count_up(&r->no_new_or_repeated);
        return E2E_REPEATED;
    }
    if (delta == 1u) {
        return accept(r, counter, delta, E2E_OK);
    }
    if (delta <= r->max_delta_counter) {
        return accept(r, counter, delta, E2E_OK_SOME_LOST);
    }
    r->no_new_or_repeated = 0;
    r->sync_counter = r->config.sync_counter_init;
    if (r->sync_counter > 0u) {
        r->max_delta_counter = r->config.max_delta_counter_init;
        r->last_valid_counter = counter;
    }
    return E2E_WRONG_SEQUENCE;
}

e2e_status_t e2e_check_no_data(e2e_receiver_t *r)
{
    count_up(&r->max_delta_counter);
    count_up(&r->no_new_or_repeated);
    return E2E_NO_NEW_DATA;
}

bool e2e_status_usable(e2e_status_t status)
{
    return status == E2E_OK || status == E2E_OK_SOME_LOST || status == E2E_INITIAL;
}
