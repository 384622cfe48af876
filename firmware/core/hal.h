/* Hardware abstraction: the only calls the portable core makes into a port.
 *
 * Each port (firmware/ports/<name>/) implements these three functions and drives the core through
 * ecu.h: it calls ecu_on_frame() for every received frame (triggered mode) or ecu_on_tick() once
 * per sample period (periodic mode; the core then fetches frames itself with hal_can_receive()),
 * and ecu_on_idle() whenever it has nothing else to do (the silence watchdog).
 */
#ifndef HAL_H
#define HAL_H

#include <stdbool.h>
#include <stdint.h>

/* One classic CAN frame: 11-bit identifier, 0..8 data bytes. */
typedef struct {
    uint32_t id;
    uint8_t len;
    uint8_t data[8];
} hal_can_frame_t;

/* Monotonic time in microseconds; wraps at 2^32 (the core only uses differences). */
uint32_t hal_time_us(void);

/* Queue a frame for transmission. false: not queued (the core counts it, it never retries). */
bool hal_can_send(const hal_can_frame_t *frame);

/* Fetch the oldest pending received frame without blocking. false: nothing pending. */
bool hal_can_receive(hal_can_frame_t *frame);

#endif
