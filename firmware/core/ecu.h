/* The ECU application: one control step per sensor frame (triggered) or per tick (periodic):
 * decode and check the sensor frame -> supervisor -> controller step (fixed point, saturating)
 * -> clamp to +-Fmax -> encode and send ForceCmd; EcuStatus every ECU_STATUS_PERIOD steps.
 * Triggered mode during bus silence: once no SensorFrame came for silence_timeout_us the ECU runs
 * the control periods itself, one per period_us (FAILSAFE, ramp, ForceCmd), until frames return.
 * No dynamic memory, no floating point; the caller owns the ecu_t (static storage). */
#ifndef ECU_H
#define ECU_H

#include <stdbool.h>
#include <stdint.h>

#include "controller.h"
#include "e2e.h"
#include "hal.h"
#include "schedule.h"
#include "supervisor.h"

#define ECU_STATUS_PERIOD       PROTO_STATUS_PERIOD_STEPS /* control steps between EcuStatus frames */
#define ECU_FAILSAFE_RAMP_US    20000u /* force reaches zero within this after a fault */
#define ECU_MAX_FRAMES_PER_TICK 16u /* periodic mode: frames drained per tick (bounds the step) */
#define ECU_NUM_INPUTS          2u  /* y = [SuspDefl, BodyAcc] raw */

typedef enum { ECU_TRIGGERED = 0, ECU_PERIODIC = 1 } ecu_run_mode_t;

typedef struct {
    ecu_run_mode_t run_mode;
    uint32_t period_us;          /* sample period T (CTRL_SAMPLE_PERIOD_US), >= 1 */
    uint32_t silence_timeout_us; /* triggered mode: bus silence that trips the watchdog, >= 1 */
} ecu_config_t;

typedef struct {
    const ctrl_tables_t *tables;
    const sched_tables_t *schedule; /* NULL: the one table `tables` (ecu_use_schedule) */
    ecu_config_t config;
    ctrl_state_t ctrl;
    sched_state_t sched;
    supervisor_t sup;
    e2e_receiver_t rx;
    e2e_sender_t force_tx;
    e2e_sender_t status_tx;
    int32_t y_held[ECU_NUM_INPUTS]; /* last accepted sample */
    int32_t force_raw;              /* last commanded force (0.1 N), |force_raw| <= Fmax */
    int32_t ramp_step_raw;          /* fail-safe decrement per period */
    uint8_t echo_counter;           /* alive counter of the sensor frame being answered */
    uint8_t steps_in_gap;           /* wrong-CRC frames, own periods since the reference moved */
    uint8_t steps_to_status;
    uint32_t last_frame_us; /* time of the last sensor frame (watchdog) */
    uint32_t last_tick_us;
    uint32_t silent_due_us; /* triggered mode, silent: when the next own period is due */
    bool silent;            /* triggered mode: the watchdog tripped and no frame came since */
    bool ticked;
    uint32_t steps;       /* control steps run, saturating */
    uint32_t tx_failures; /* frames hal_can_send() refused, saturating */
} ecu_t;

/* false (and the ECU unusable) when the tables fail ctrl_tables_valid(), do not have
 * ECU_NUM_INPUTS inputs, or the config is out of range. Reads hal_time_us(). */
bool ecu_init(ecu_t *ecu, const ctrl_tables_t *tables, const ecu_config_t *config);

/* From now on run the load schedule instead of the one table (EcuStatus.ActiveTable names the
 * active table); false, and nothing changed, when ecu_init() failed or the schedule fails
 * sched_tables_valid(), has not ECU_NUM_INPUTS inputs or another force limit than the tables. */
bool ecu_use_schedule(ecu_t *ecu, const sched_tables_t *schedule);

/* Triggered mode: one received frame; a SensorFrame runs one control step and is answered by one
 * ForceCmd. Other identifiers are ignored. */
void ecu_on_frame(ecu_t *ecu, const hal_can_frame_t *frame);

/* Periodic mode: once per period; drains hal_can_receive() and runs one control step with the
 * newest accepted sample. */
void ecu_on_tick(ecu_t *ecu);

/* Triggered mode, whenever the port is idle and at the latest when ecu_idle_due_us() says: the
 * bus-silence watchdog. No SensorFrame for more than silence_timeout_us (after the first one):
 * FAILSAFE (sensor timeout) with an EcuStatus at once, and from then on one control period per
 * period_us run by this call (ramp, ForceCmd, EcuStatus every ECU_STATUS_PERIOD) until a frame
 * comes. A late call runs one due period; periods more than the ramp's length late are skipped. */
void ecu_on_idle(ecu_t *ecu);

/* Triggered mode: microseconds from now until ecu_on_idle() has work (0: now), or UINT32_MAX
 * when it has none until a frame arrives (before the first frame, or another run mode). The
 * port arms its timer with this after every call into the core. */
uint32_t ecu_idle_due_us(const ecu_t *ecu);

#endif
