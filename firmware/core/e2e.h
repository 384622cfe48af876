/* End-to-end protection of CAN frames: AUTOSAR E2E Profile 1, data-ID mode BOTH, with the E2E header
 * at byte offset 0 (CRC in byte 0, alive counter in the low nibble of byte 1).
 *
 *   CRC = Crc_CalculateCRC8(data[1..7], 7, Crc_CalculateCRC8(&id_hi, 1,
 *             Crc_CalculateCRC8(&id_lo, 1, 0xFF, false), false), false) ^ 0xFF
 *
 * with Crc_CalculateCRC8 as the AUTOSAR CRC library defines it (SAE J1850, polynomial 0x1D, initial
 * value 0xFF, XOR value 0xFF; a call that is not the first starts from start_value ^ 0xFF). The
 * chain therefore runs the register from 0x00 over [id_lo, id_hi, data[1..7]] without a final XOR.
 * The receiver is E2E_P01Check; docs/architecture.md, "CAN protocol". */
#ifndef E2E_H
#define E2E_H

#include <stdbool.h>
#include <stddef.h>
#include <stdint.h>

#define E2E_COUNTER_MODULUS 15u /* counter 0..14, then 0; 15 is never sent */
#define E2E_MAX_COUNTER     14u /* also the ceiling of the receiver's MaxDeltaCounter */
#define E2E_FRAME_LEN       8u

/* Receiver statuses, E2E_P01CheckStatusType. */
typedef enum {
    E2E_OK = 0,         /* delta 1 */
    E2E_OK_SOME_LOST,   /* 2 <= delta <= MaxDeltaCounter: delta - 1 frames lost */
    E2E_WRONG_SEQUENCE, /* delta > MaxDeltaCounter */
    E2E_REPEATED,       /* delta 0 */
    E2E_WRONG_CRC,      /* CRC mismatch, a length other than 8, or a counter of 15 */
    E2E_NO_NEW_DATA,    /* e2e_check_no_data(): nothing received this period */
    E2E_INITIAL,        /* first frame with a good CRC after e2e_receiver_reset() */
    E2E_SYNC            /* counter continuous again, but fewer than SyncCounterInit such frames
                          * since a wrong sequence or a long run of no new / repeated data */
} e2e_status_t;

/* E2E_P01ConfigType, the receiver part (the data ID and the offsets are fixed, see above). */
typedef struct {
    uint8_t max_delta_counter_init;      /* MaxDeltaCounterInit, 0..14 */
    uint8_t max_no_new_or_repeated_data; /* MaxNoNewOrRepeatedData, 0..14 */
    uint8_t sync_counter_init;           /* SyncCounterInit, 0..14 (0: no SYNC phase) */
} e2e_config_t;

typedef struct {
    uint8_t counter; /* next counter to send, 0..14 */
} e2e_sender_t;

/* E2E_P01CheckStateType. */
typedef struct {
    e2e_config_t config;
    bool wait_for_first_data;
    uint8_t last_valid_counter;
    uint8_t max_delta_counter;  /* grows by one per check, back to the init value on acceptance */
    uint8_t lost;               /* LostData: frames lost before the last accepted frame */
    uint8_t no_new_or_repeated; /* NoNewOrRepeatedDataCounter, saturating at 14 */
    uint8_t sync_counter;
} e2e_receiver_t;

/* Crc_CalculateCRC8: CRC-8 SAE J1850 of len bytes (table driven, one lookup per byte). First call:
 * register 0xFF; otherwise start_value ^ 0xFF (the previous result). Result XORed with 0xFF.
 * Check value: "123456789" -> 0x4B. */
uint8_t e2e_crc8(const uint8_t *data, size_t len, uint8_t start_value, bool is_first_call);

/* The Profile 1 CRC of a frame (the chain above); data[0] is not read. */
uint8_t e2e_frame_crc(uint16_t data_id, const uint8_t data[E2E_FRAME_LEN]);

void e2e_sender_reset(e2e_sender_t *s);

/* E2E_P01Protect: write the sender's counter into the low nibble of data[1] (high nibble kept),
 * the CRC into data[0], then advance the counter modulo 15. */
void e2e_protect(e2e_sender_t *s, uint16_t data_id, uint8_t data[E2E_FRAME_LEN]);

/* E2E_P01CheckInit with the given configuration (values above 14 are limited to 14). */
void e2e_receiver_init(e2e_receiver_t *r, const e2e_config_t *config);

/* E2E_P01CheckInit, keeping the configuration: the next good frame is INITIAL. */
void e2e_receiver_reset(e2e_receiver_t *r);

/* E2E_P01Check with NewDataAvailable = TRUE: classify one received frame of len bytes. Every call
 * first raises MaxDeltaCounter by one (up to 14), so the accepted gap grows with the calls since
 * the last accepted frame. A wrong CRC leaves the rest of the state; a wrong sequence re-bases
 * the reference counter only when SyncCounterInit > 0. A counter of 15 (AUTOSAR: an input error,
 * the frame cannot come from a Profile 1 sender) is reported as WRONG_CRC. */
e2e_status_t e2e_check(e2e_receiver_t *r, uint16_t data_id, const uint8_t *data, uint8_t len);

/* E2E_P01Check with NewDataAvailable = FALSE (a period without a frame): NO_NEW_DATA. */
e2e_status_t e2e_check_no_data(e2e_receiver_t *r);

/* true for the statuses whose frame data may be used: OK, OK_SOME_LOST, INITIAL. */
bool e2e_status_usable(e2e_status_t status);

#endif
