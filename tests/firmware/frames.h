/* Test-side frame builders and decoders (the bench's view of the bus). */
#ifndef FRAMES_H
#define FRAMES_H

#include <stdbool.h>
#include <stdint.h>

#include "hal.h"

/* A SensorFrame with a correct CRC. */
hal_can_frame_t sensor_frame(uint8_t counter, int16_t defl_raw, int16_t acc_raw);

typedef struct {
    bool crc_ok;
    uint8_t counter;
    uint8_t echo;
    int16_t force;
} force_cmd_t;

typedef struct {
    bool crc_ok;
    uint8_t counter;
    uint8_t mode;
    uint8_t flags;
    uint16_t rejected;
    uint16_t missed;
    uint8_t overruns;
    uint8_t active_table;
} ecu_status_t;

/* false when the frame has another identifier or length. */
bool decode_force(const hal_can_frame_t *frame, force_cmd_t *out);
bool decode_status(const hal_can_frame_t *frame, ecu_status_t *out);

#endif
