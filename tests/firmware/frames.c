#include "frames.h"

#include "e2e.h"
#include "suspension.h"

hal_can_frame_t sensor_frame(uint8_t counter, int16_t defl_raw, int16_t acc_raw)
{
    struct suspension_sensor_frame_t msg = {0, counter, defl_raw, acc_raw};
    hal_can_frame_t frame = {SUSPENSION_SENSOR_FRAME_FRAME_ID, 8, {0}};
    (void)suspension_sensor_frame_pack(frame.data, &msg, sizeof frame.data);
    frame.data[0] = e2e_frame_crc(SUSPENSION_SENSOR_FRAME_FRAME_ID, frame.data);
    return frame;
}

bool decode_force(const hal_can_frame_t *frame, force_cmd_t *out)
{
    struct suspension_force_cmd_t msg;
    if (frame->id != SUSPENSION_FORCE_CMD_FRAME_ID || frame->len != 8u ||
        suspension_force_cmd_unpack(&msg, frame->data, frame->len) != 0) {
        return false;
    }
    out->crc_ok = (msg.force_crc == e2e_frame_crc(SUSPENSION_FORCE_CMD_FRAME_ID, frame->data));
    out->counter = msg.force_counter;
    out->echo = msg.sensor_counter_echo;
    out->force = msg.force;
    return true;
}

bool decode_status(const hal_can_frame_t *frame, ecu_status_t *out)
{
    struct suspension_ecu_status_t msg;
    if (frame->id != SUSPENSION_ECU_STATUS_FRAME_ID || frame->len != 8u ||
        suspension_ecu_status_unpack(&msg, frame->data, frame->len) != 0) {
        return false;
    }
    out->crc_ok = (msg.status_crc == e2e_frame_crc(SUSPENSION_ECU_STATUS_FRAME_ID, frame->data));
    out->counter = msg.status_counter;
    out->mode = msg.ecu_mode;
    out->flags = msg.fault_flags;
    out->rejected = msg.rejected_frames;
    out->missed = msg.missed_frames;
    out->overruns = msg.overruns;
    out->active_table = msg.active_table;
    return true;
}
