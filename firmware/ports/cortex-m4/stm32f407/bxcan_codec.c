/* The pure half of the bxCAN driver: bit timing and the mailbox word layout (RM0090 32.7.5,
 * 32.9.3). No register access, so the host tests (tests/cortex_m4/) run it on plain memory. */
#include "bxcan.h"

bool bxcan_bit_timing(uint32_t pclk_hz, uint32_t bitrate, bxcan_timing_t *timing)
{
    const uint32_t target_permille = 875u;
    bool found = false;
    uint32_t best_error = UINT32_MAX;

    if (bitrate == 0u) {
        return false;
    }
    for (uint32_t tq = 25u; tq >= 8u; --tq) { /* quanta per bit */
        if (pclk_hz % bitrate != 0u || (pclk_hz / bitrate) % tq != 0u) {
            continue;
        }
        const uint32_t brp = pclk_hz / bitrate / tq;
        if (brp < 1u || brp > 1024u) {
            continue;
        }
        /* Sample point (1 + ts1) / tq nearest the target, 1 <= ts1 <= 16 and 2 <= ts2 <= 8 (one
         * quantum after the sample point is too short for resynchronisation at SJW > 1). */
        for (uint32_t ts2 = 2u; ts2 <= 8u; ++ts2) {
            const uint32_t ts1 = tq - 1u - ts2;
            if (ts1 < 1u || ts1 > 16u) {
                continue;
            }
            const uint32_t permille = (1000u * (1u + ts1) + tq / 2u) / tq;
            const uint32_t error = permille > target_permille ? permille - target_permille
                                                              : target_permille - permille;
            if (error < best_error) {
                best_error = error;
                timing->brp = (uint16_t)brp;
                timing->ts1 = (uint8_t)ts1;
                timing->ts2 = (uint8_t)ts2;
                timing->sjw = (uint8_t)(ts2 < 4u ? ts2 : 4u);
                timing->sample_permille = (uint16_t)permille;
                found = true;
            }
        }
    }
    return found;
}

uint32_t bxcan_btr(const bxcan_timing_t *timing)
{
    return ((uint32_t)timing->brp - 1u) | ((uint32_t)timing->ts1 - 1u) << 16 |
           ((uint32_t)timing->ts2 - 1u) << 20 | ((uint32_t)timing->sjw - 1u) << 24;
}

void bxcan_fill_mailbox(bxcan_mailbox_t *box, const hal_can_frame_t *frame)
{
    uint32_t low = 0u, high = 0u;
    for (unsigned i = 0; i < 4u; ++i) {
        low |= (uint32_t)(i < frame->len ? frame->data[i] : 0u) << (8u * i);
        high |= (uint32_t)(i + 4u < frame->len ? frame->data[i + 4u] : 0u) << (8u * i);
    }
    box->DTR = frame->len;
    box->DLR = low;
    box->DHR = high;
    box->IR = frame->id << CAN_IR_STID_SHIFT;
}

void bxcan_read_mailbox(const bxcan_mailbox_t *box, hal_can_frame_t *frame)
{
    const uint32_t low = box->DLR, high = box->DHR;
    const uint32_t dlc = box->DTR & 0xFu;
    frame->id = box->IR >> CAN_IR_STID_SHIFT;
    frame->len = (uint8_t)(dlc > 8u ? 8u : dlc); /* DLC 9..15 still means 8 data bytes */
    for (unsigned i = 0; i < 4u; ++i) {
        frame->data[i] = (uint8_t)(low >> (8u * i));
        frame->data[i + 4u] = (uint8_t)(high >> (8u * i));
    }
}
