#include "ecu.h"

#include <stddef.h>

#include "suspension.h"

/* SensorFrame receiver (E2E_P01ConfigType): the frame after an accepted one may be up to
 * MaxDeltaCounterInit + 1 = 3 counter steps on (two lost), one more per check since; a wrong
 * sequence re-bases the counter and the next continuous frame is SYNC (not used), so a sender
 * restart seen before ACTIVE costs one frame. */
static const e2e_config_t sensor_e2e = {2u, E2E_MAX_COUNTER, 1u};

static uint32_t add_sat32(uint32_t a)
{
    return (a == UINT32_MAX) ? a : a + 1u;
}

static void send(ecu_t *ecu, const hal_can_frame_t *frame)
{
    if (!hal_can_send(frame)) {
        ecu->tx_failures = add_sat32(ecu->tx_failures);
    }
}

/* Start a DLC-8 frame; the codec fills bytes 1..7, e2e_protect() the counter and byte 0. */
static hal_can_frame_t empty_frame(uint32_t id)
{
    hal_can_frame_t frame = {id, E2E_FRAME_LEN, {0, 0, 0, 0, 0, 0, 0, 0}};
    return frame;
}

static void send_force(ecu_t *ecu)
{
    struct suspension_force_cmd_t msg = {0, 0, 0, 0};
    msg.sensor_counter_echo = ecu->echo_counter;
    msg.force = (int16_t)ecu->force_raw;
    hal_can_frame_t frame = empty_frame(SUSPENSION_FORCE_CMD_FRAME_ID);
    (void)suspension_force_cmd_pack(frame.data, &msg, sizeof frame.data);
    e2e_protect(&ecu->force_tx, SUSPENSION_FORCE_CMD_FRAME_ID, frame.data);
    send(ecu, &frame);
}

static void send_status(ecu_t *ecu)
{
    struct suspension_ecu_status_t msg = {0, 0, 0, 0, 0, 0, 0, 0};
    msg.ecu_mode = (uint8_t)ecu->sup.mode;
    msg.fault_flags = sup_take_flags(&ecu->sup);
    msg.rejected_frames = ecu->sup.rejected;
    msg.missed_frames = ecu->sup.missed;
    msg.overruns = ecu->sup.overruns;
    msg.active_table = (ecu->schedule != NULL) ? ecu->sched.active : 0u;
    hal_can_frame_t frame = empty_frame(SUSPENSION_ECU_STATUS_FRAME_ID);
    (void)suspension_ecu_status_pack(frame.data, &msg, sizeof frame.data);
    e2e_protect(&ecu->status_tx, SUSPENSION_ECU_STATUS_FRAME_ID, frame.data);
    send(ecu, &frame);
}

/* A fault re-synchronises the receiver, so the first good frame after it is E2E INITIAL. */
static void resync_on_failsafe_entry(ecu_t *ecu, sup_mode_t before)
{
    if (ecu->sup.mode == SUP_FAILSAFE && before != SUP_FAILSAFE) {
        e2e_receiver_reset(&ecu->rx);
    }
}

static void count_step_in_gap(ecu_t *ecu)
{
    if (ecu->steps_in_gap < UINT8_MAX) {
        ++ecu->steps_in_gap;
    }
}

/* E2E check, decode and supervision of one SensorFrame; true when its sample was accepted (it is
 * then in y_held). */
static bool take_sensor_frame(ecu_t *ecu, const hal_can_frame_t *frame)
{
    const sup_mode_t before = ecu->sup.mode;
    ecu->echo_counter = (uint8_t)(frame->data[1] & 0x0Fu);
    const e2e_status_t status =
        e2e_check(&ecu->rx, SUSPENSION_SENSOR_FRAME_FRAME_ID, frame->data, frame->len);
    struct suspension_sensor_frame_t msg = {0, 0, 0, 0};
    bool in_range = false;
    if (e2e_status_usable(status)) {
        (void)suspension_sensor_frame_unpack(&msg, frame->data, frame->len);
        in_range = suspension_sensor_frame_susp_defl_is_in_range(msg.susp_defl) &&
                   suspension_sensor_frame_body_acc_is_in_range(msg.body_acc);
    }
    /* Triggered mode: counter slots in the gap that arrived with a wrong CRC, or that the ECU's
     * own silent periods stood in for, were steps already; only the rest never arrived. Periodic
     * mode counts the empty periods instead. */
    if (status == E2E_OK_SOME_LOST && ecu->config.run_mode == ECU_TRIGGERED &&
        ecu->rx.lost > ecu->steps_in_gap) {
        sup_on_lost(&ecu->sup, (uint8_t)(ecu->rx.lost - ecu->steps_in_gap));
    }
    if (status == E2E_WRONG_CRC) {
        count_step_in_gap(ecu);
    } else {
        ecu->steps_in_gap = 0; /* the receiver's reference counter moved */
    }
    const bool accepted = sup_on_frame(&ecu->sup, status, in_range);
    if (accepted) {
        ecu->y_held[0] = msg.susp_defl;
        ecu->y_held[1] = msg.body_acc;
    }
    resync_on_failsafe_entry(ecu, before);
    return accepted;
}

static int32_t toward_zero(int32_t force, int32_t step)
{
    if (force > step) {
        return force - step;
    }
    if (force < -step) {
        return force + step;
    }
    return 0;
}

/* The end of one control period: supervisor decision, controller step or fail-safe ramp,
 * ForceCmd, and EcuStatus every ECU_STATUS_PERIOD steps. */
static void run_period(ecu_t *ecu, sup_period_t period)
{
    const sup_mode_t before = ecu->sup.mode;
    const sup_action_t action = sup_on_period(&ecu->sup, period);
    resync_on_failsafe_entry(ecu, before);
    if (action == SUP_RUN_RESET) {
        ctrl_reset(&ecu->ctrl);
        sched_reset(&ecu->sched);
    }
    /* |force| <= Fmax by construction: ctrl_step clamps, sched_step crossfades clamped forces,
     * the ramp only shrinks |force|. */
    if (action == SUP_RAMP) {
        ecu->force_raw = toward_zero(ecu->force_raw, ecu->ramp_step_raw);
    } else if (ecu->schedule != NULL) {
        ecu->force_raw = sched_step(&ecu->sched, ecu->schedule, ecu->y_held);
    } else {
        ecu->force_raw = ctrl_step(&ecu->ctrl, ecu->tables, ecu->y_held);
    }
    send_force(ecu);
    ecu->steps = add_sat32(ecu->steps);
    if (--ecu->steps_to_status == 0u) {
        ecu->steps_to_status = ECU_STATUS_PERIOD;
        send_status(ecu);
    }
}

/* Periodic mode only: there T is the ECU's own deadline. In triggered mode the sender sets the pace
 * (in the bench's lock-step it waits for each answer), so a step's wall-clock time against T says
 * nothing about the loop and is not counted. */
static void check_duration(ecu_t *ecu, uint32_t start_us)
{
    if (hal_time_us() - start_us > ecu->config.period_us) {
        sup_on_overrun(&ecu->sup);
    }
}

bool ecu_init(ecu_t *ecu, const ctrl_tables_t *tables, const ecu_config_t *config)
{
    ecu->tables = NULL;
    ecu->schedule = NULL;
    if (!ctrl_tables_valid(tables) || tables->ny != ECU_NUM_INPUTS || config == NULL ||
        config->period_us == 0u || config->silence_timeout_us == 0u ||
        (config->run_mode != ECU_TRIGGERED && config->run_mode != ECU_PERIODIC)) {
        return false;
    }
    ecu->tables = tables;
    ecu->config = *config;
    /* n ramp periods fit in ECU_FAILSAFE_RAMP_US; ceil(Fmax / n) per period reaches zero in n. */
    uint32_t ramp_periods = ECU_FAILSAFE_RAMP_US / config->period_us;
    ramp_periods = (ramp_periods == 0u) ? 1u : ramp_periods;
    ecu->ramp_step_raw =
        (int32_t)(((uint32_t)tables->force_limit_raw + ramp_periods - 1u) / ramp_periods);
    ctrl_reset(&ecu->ctrl);
    sup_init(&ecu->sup, (uint16_t)ramp_periods);
    e2e_receiver_init(&ecu->rx, &sensor_e2e);
    e2e_sender_reset(&ecu->force_tx);
    e2e_sender_reset(&ecu->status_tx);
    for (unsigned i = 0; i < ECU_NUM_INPUTS; ++i) {
        ecu->y_held[i] = 0;
    }
    ecu->force_raw = 0;
    ecu->echo_counter = 0;
    ecu->steps_in_gap = 0;
    ecu->steps_to_status = ECU_STATUS_PERIOD;
    ecu->last_frame_us = hal_time_us();
    ecu->last_tick_us = ecu->last_frame_us;
    ecu->silent_due_us = ecu->last_frame_us;
    ecu->silent = false;
    ecu->ticked = false;
    ecu->steps = 0;
    ecu->tx_failures = 0;
    return true;
}

bool ecu_use_schedule(ecu_t *ecu, const sched_tables_t *schedule)
{
    if (ecu->tables == NULL || !sched_tables_valid(schedule) ||
        schedule->bands[0].table->ny != ECU_NUM_INPUTS ||
        schedule->bands[0].table->force_limit_raw != ecu->tables->force_limit_raw) {
        return false;
    }
    ecu->schedule = schedule;
    sched_start(&ecu->sched, schedule);
    return true;
}

void ecu_on_frame(ecu_t *ecu, const hal_can_frame_t *frame)
{
    if (ecu->tables == NULL || frame->id != SUSPENSION_SENSOR_FRAME_FRAME_ID) {
        return;
    }
    ecu->last_frame_us = hal_time_us();
    ecu->silent = false;
    const bool accepted = take_sensor_frame(ecu, frame);
    run_period(ecu, accepted ? SUP_PERIOD_NEW_SAMPLE : SUP_PERIOD_REJECTED);
}

void ecu_on_tick(ecu_t *ecu)
{
    if (ecu->tables == NULL) {
        return;
    }
    const uint32_t start_us = hal_time_us();
    const uint32_t period_us = ecu->config.period_us;
    if (ecu->ticked && start_us - ecu->last_tick_us > period_us + period_us / 2u) {
        sup_on_overrun(&ecu->sup); /* the previous period ran long enough to delay this tick */
    }
    ecu->ticked = true;
    ecu->last_tick_us = start_us;

    bool any_frame = false;
    bool accepted = false;
    hal_can_frame_t frame;
    for (unsigned n = 0; n < ECU_MAX_FRAMES_PER_TICK && hal_can_receive(&frame); ++n) {
        if (frame.id == SUSPENSION_SENSOR_FRAME_FRAME_ID) {
            any_frame = true;
            if (take_sensor_frame(ecu, &frame)) {
                accepted = true;
            }
        }
    }
    if (!any_frame) {
        (void)e2e_check_no_data(&ecu->rx); /* widens the counter gap the next frame may have */
    }
    run_period(ecu, accepted ? SUP_PERIOD_NEW_SAMPLE
                             : (any_frame ? SUP_PERIOD_REJECTED : SUP_PERIOD_NO_FRAME));
    check_duration(ecu, start_us);
}

/* The watchdog has work: triggered mode, after the first frame (INIT has nothing to supervise
 * and sends nothing until then). */
static bool watching(const ecu_t *ecu)
{
    return ecu->tables != NULL && ecu->config.run_mode == ECU_TRIGGERED &&
           ecu->sup.mode != SUP_INIT;
}

/* now at or after due, on the wrapping microsecond clock (due at most 2^31 us away) */
static bool reached(uint32_t now, uint32_t due)
{
    return now - due < 0x80000000u;
}

void ecu_on_idle(ecu_t *ecu)
{
    if (!watching(ecu)) {
        return;
    }
    const uint32_t now = hal_time_us();
    if (!ecu->silent) {
        if (now - ecu->last_frame_us <= ecu->config.silence_timeout_us) {
            return;
        }
        const sup_mode_t before = ecu->sup.mode;
        sup_on_silence(&ecu->sup);
        if (ecu->sup.mode != before) {
            resync_on_failsafe_entry(ecu, before);
            send_status(ecu); /* say why at once, before the first own period's ForceCmd */
        }
        ecu->silent = true;
        ecu->silent_due_us = now;
    }
    if (!reached(now, ecu->silent_due_us)) {
        return;
    }
    /* A period without a frame, as a periodic tick without one: E2E NO_NEW_DATA, then the
     * supervisor's decision (FAILSAFE ramps) and the ForceCmd. */
    (void)e2e_check_no_data(&ecu->rx);
    count_step_in_gap(ecu);
    run_period(ecu, SUP_PERIOD_NO_FRAME);
    ecu->silent_due_us += ecu->config.period_us;
    if (reached(now, ecu->silent_due_us) && now - ecu->silent_due_us > ECU_FAILSAFE_RAMP_US) {
        ecu->silent_due_us = now + ecu->config.period_us; /* far behind: skip, do not burst */
    }
}

uint32_t ecu_idle_due_us(const ecu_t *ecu)
{
    if (!watching(ecu)) {
        return UINT32_MAX;
    }
    const uint32_t now = hal_time_us();
    if (!ecu->silent) {
        const uint32_t quiet = now - ecu->last_frame_us;
        return (quiet > ecu->config.silence_timeout_us)
                   ? 0u
                   : ecu->config.silence_timeout_us - quiet + 1u;
    }
    return reached(now, ecu->silent_due_us) ? 0u : ecu->silent_due_us - now;
}
