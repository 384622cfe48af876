/* Mock HAL for the host tests: a settable clock and in-memory CAN queues. */
#ifndef MOCK_HAL_H
#define MOCK_HAL_H

#include <stdbool.h>
#include <stddef.h>
#include <stdint.h>

#include "hal.h"

#define MOCK_QUEUE_LEN 1024u

/* Empty queues, time 0, sends accepted, no automatic clock advance. */
void mock_hal_reset(void);
void mock_set_time(uint32_t us);
void mock_advance(uint32_t us);
/* Every hal_time_us() call advances the clock by us after reading it (slow steps). */
void mock_set_time_per_call(uint32_t us);
/* hal_can_send() refuses (returns false) while set. */
void mock_set_tx_refuse(bool refuse);

/* Queue a frame for hal_can_receive(); false when the queue is full. */
bool mock_rx_push(const hal_can_frame_t *frame);

/* Frames accepted by hal_can_send() since the last mock_tx_clear() (at most MOCK_QUEUE_LEN kept:
 * mock_tx() indexes the latest ones, 0 = oldest kept). */
size_t mock_tx_count(void);
const hal_can_frame_t *mock_tx(size_t index);
void mock_tx_clear(void);

#endif
