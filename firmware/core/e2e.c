#include "e2e.h"

#define CRC8_INIT 0xFFu
#define CRC8_XOR_OUT 0xFFu

/* CRC of a register whose high nibble is n and low nibble 0, after 4 MSB-first shifts through
 * polynomial 0x1D (x^8 + x^4 + x^3 + x^2 + 1): T[n] = (n x^8) mod P(x), for n = n3 x^3 + .. + n0. */
static const uint8_t crc8_nibble[16] = {0x00, 0x1D, 0x3A, 0x27, 0x74, 0x69, 0x4E, 0x53,
                                        0xE8, 0xF5, 0xD2, 0xCF, 0x9C, 0x81, 0xA6, 0xBB};

/* CRC-8 SAE J1850 without the init value and final XOR, continued from crc. Each byte goes through
 * the register as two 4-bit steps: the low nibble only shifts up (it cannot reach bit 7 within 4
 * shifts), the high nibble contributes its table entry. */
static uint8_t crc8_update(uint8_t crc, const uint8_t *data, size_t len)
{
    for (size_t i = 0; i < len; ++i) {
        crc = (uint8_t)(crc ^ data[i]);
        crc = (uint8_t)(((unsigned)crc << 4) ^ crc8_nibble[crc >> 4]);
        crc = (uint8_t)(((unsigned)crc << 4) ^ crc8_nibble[crc >> 4]);
    }
    return crc;
}

uint8_t e2e_crc8(const uint8_t *data, size_t len)
{
    return (uint8_t)(crc8_update(CRC8_INIT, data, len) ^ CRC8_XOR_OUT);
}

uint8_t e2e_frame_crc(uint16_t data_id, const uint8_t data[E2E_FRAME_LEN])
{
    const uint8_t id_bytes[2] = {(uint8_t)(data_id & 0xFFu), (uint8_t)(data_id >> 8)};
    const uint8_t crc = crc8_update(CRC8_INIT, id_bytes, sizeof id_bytes);
    return (uint8_t)(crc8_update(crc, &data[1], E2E_FRAME_LEN - 1u) ^ CRC8_XOR_OUT);
}

void e2e_sender_reset(e2e_sender_t *s)
{
    s->counter = 0;
}

void e2e_protect(e2e_sender_t *s, uint16_t data_id, uint8_t data[E2E_FRAME_LEN])
{
    data[1] = (uint8_t)((data[1] & 0xF0u) | s->counter);
    s->counter = (uint8_t)((s->counter + 1u) % E2E_COUNTER_MODULUS);
    data[0] = e2e_frame_crc(data_id, data);
}

void e2e_receiver_reset(e2e_receiver_t *r)
{
    r->synced = false;
    r->last_counter = 0;
    r->lost = 0;
}

e2e_status_t e2e_check(e2e_receiver_t *r, uint16_t data_id, const uint8_t *data, uint8_t len)
{
    r->lost = 0;
    if (len != E2E_FRAME_LEN || data[0] != e2e_frame_crc(data_id, data)) {
        return E2E_WRONG_CRC;
    }
    const uint8_t counter = (uint8_t)(data[1] & 0x0Fu);
    if (counter >= E2E_COUNTER_MODULUS) {
        return E2E_WRONG_SEQUENCE; /* 15 is never sent: the sender is broken, keep the reference */
    }
    if (!r->synced) {
        r->synced = true;
        r->last_counter = counter;
        return E2E_INITIAL;
    }
    const uint8_t delta =
        (uint8_t)((counter + E2E_COUNTER_MODULUS - r->last_counter) % E2E_COUNTER_MODULUS);
    if (delta == 0u) {
        return E2E_REPEATED;
    }
    r->last_counter = counter;
    if (delta == 1u) {
        return E2E_OK;
    }
    if (delta <= E2E_MAX_DELTA_COUNTER) {
        r->lost = (uint8_t)(delta - 1u);
        return E2E_OK_SOME_LOST;
    }
    return E2E_WRONG_SEQUENCE;
}

bool e2e_status_usable(e2e_status_t status)
{
    return status == E2E_OK || status == E2E_OK_SOME_LOST || status == E2E_INITIAL;
}
