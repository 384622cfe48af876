/* End-to-end protection of CAN frames as AUTOSAR E2E Profile 1 does it (data-ID mode BOTH):
 * byte 0 = CRC-8 SAE J1850 over [id & 0xFF, id >> 8, byte1 .. byte(len-1)], low nibble of
 * byte 1 = alive counter 0..14 (then 0). Exact definition: docs/architecture.md, "CAN protocol". */
#ifndef E2E_H
#define E2E_H

#include <stdbool.h>
#include <stddef.h>
#include <stdint.h>

#define E2E_COUNTER_MODULUS 15u
#define E2E_MAX_DELTA_COUNTER 3u   /* delta 2..3: OK_SOME_LOST; larger: WRONG_SEQUENCE */
#define E2E_FRAME_LEN 8u

typedef enum {
    E2E_OK = 0,          /* delta 1 */
    E2E_OK_SOME_LOST,    /* 2 <= delta <= 3: delta - 1 frames lost */
    E2E_WRONG_SEQUENCE,  /* delta > 3, or a counter outside 0..14 */
    E2E_REPEATED,        /* delta 0 */
    E2E_WRONG_CRC,       /* CRC mismatch or a length other than 8 */
    E2E_NO_NEW_DATA,     /* nothing received in a period: never returned by e2e_check; the ECU
                          * reports such a period to the supervisor as SUP_PERIOD_NO_FRAME */
    E2E_INITIAL          /* first frame accepted after e2e_receiver_reset() */
} e2e_status_t;

typedef struct {
    uint8_t counter;     /* next counter to send, 0..14 */
} e2e_sender_t;

typedef struct {
    bool synced;         /* false until the first frame with a good CRC */
    uint8_t last_counter;
    uint8_t lost;        /* frames lost before the last checked frame (OK_SOME_LOST: delta - 1) */
} e2e_receiver_t;

/* CRC-8 SAE J1850: polynomial 0x1D, init 0xFF, final XOR 0xFF ("123456789" -> 0x4B). */
uint8_t e2e_crc8(const uint8_t *data, size_t len);

/* The frame's CRC: e2e_crc8 of [id & 0xFF, id >> 8, data[1..7]]. */
uint8_t e2e_frame_crc(uint16_t data_id, const uint8_t data[E2E_FRAME_LEN]);

void e2e_sender_reset(e2e_sender_t *s);

/* Write the sender's counter into the low nibble of data[1] (high nibble kept), advance it, then
 * write the CRC into data[0]. */
void e2e_protect(e2e_sender_t *s, uint16_t data_id, uint8_t data[E2E_FRAME_LEN]);

void e2e_receiver_reset(e2e_receiver_t *r);

/* Classify one received frame of len bytes (every protocol frame has E2E_FRAME_LEN). Frames with a good CRC move the receiver's reference counter
 * (also on WRONG_SEQUENCE, which therefore re-synchronises, as Profile 1 does); frames with a bad
 * CRC or wrong length leave the receiver untouched. */
e2e_status_t e2e_check(e2e_receiver_t *r, uint16_t data_id, const uint8_t *data, uint8_t len);

/* true for the statuses whose frame data may be used: OK, OK_SOME_LOST, INITIAL. */
bool e2e_status_usable(e2e_status_t status);

#endif
