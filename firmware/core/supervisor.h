/* Safety supervisor: decides, once per control period, whether the controller runs, and counts
 * and reports faults (EcuStatus). Pure state machine: no time, no I/O (ecu.c feeds it).
 *
 *   INIT ──good sample──► ACTIVE ──fault──► FAILSAFE ──good sample──► RECOVERY
 *                           ▲                   ▲                        │ any bad frame/period
 *                           │                   └────────────────────────┤
 *                           └──── run of recovery_periods good periods ──┘ (controller reset)
 *
 * Faults (ACTIVE/RECOVERY): 3 consecutive periods without a usable sample (lost, rejected or
 * none), more than SUP_ERROR_LIMIT wrong-CRC or repeated frames within the last SUP_ERROR_WINDOW
 * frames, any wrong-sequence frame, any out-of-range signal, the bus-silence watchdog. */
#ifndef SUPERVISOR_H
#define SUPERVISOR_H

#include <stdbool.h>
#include <stdint.h>

#include "e2e.h"
#include "protocol_constants.h"

/* Values of the EcuStatus.EcuMode signal: the DBC's value table (generated). */
typedef enum {
    SUP_INIT = PROTO_ECU_MODE_INIT,
    SUP_ACTIVE = PROTO_ECU_MODE_ACTIVE,
    SUP_FAILSAFE = PROTO_ECU_MODE_FAILSAFE,
    SUP_RECOVERY = PROTO_ECU_MODE_RECOVERY
} sup_mode_t;

/* Bits of the EcuStatus.FaultFlags signal: the DBC's FaultBits attribute (generated). */
#define SUP_FAULT_SENSOR_TIMEOUT PROTO_FAULT_SENSOR_TIMEOUT
#define SUP_FAULT_CRC            PROTO_FAULT_CRC_ERRORS
#define SUP_FAULT_SEQUENCE       PROTO_FAULT_SEQUENCE_ERRORS
#define SUP_FAULT_RANGE          PROTO_FAULT_SIGNAL_OUT_OF_RANGE
#define SUP_FAULT_OVERRUN        PROTO_FAULT_LOOP_OVERRUN
#define SUP_FAULT_REPEATED       PROTO_FAULT_REPEATED_FRAMES

#define SUP_MISSING_LIMIT        3u  /* consecutive periods without a usable sample -> fail-safe */
#define SUP_ERROR_WINDOW         16u /* frames in the CRC / repeated-frame history */
#define SUP_ERROR_LIMIT          3u  /* more than this many in the window -> fail-safe */
#define SUP_RECOVERY_MIN_PERIODS 50u

/* What one control period brought. */
typedef enum {
    SUP_PERIOD_NEW_SAMPLE, /* at least one frame accepted */
    SUP_PERIOD_REJECTED,   /* frames arrived, none usable */
    SUP_PERIOD_NO_FRAME    /* nothing arrived (E2E NO_NEW_DATA) */
} sup_period_t;

/* What the ECU does with the controller this period. */
typedef enum {
    SUP_RUN,       /* step with the newest accepted sample (held for at most 2 periods) */
    SUP_RUN_RESET, /* reset the controller state to x = 0, then step with this period's sample */
    SUP_RAMP       /* controller idle, force ramps towards zero */
} sup_action_t;

typedef struct {
    sup_mode_t mode;
    uint8_t cause;           /* fault flags that put the ECU in FAILSAFE (kept until ACTIVE) */
    uint8_t events;          /* fault flags seen since the last sup_take_flags() */
    uint8_t missing_run;     /* consecutive periods without a usable sample (saturating) */
    uint16_t crc_history;    /* bit i: the i-th latest frame had a wrong CRC */
    uint16_t repeat_history; /* bit i: the i-th latest frame was repeated */
    uint16_t good_run;       /* RECOVERY: consecutive good periods */
    uint16_t recovery_periods;
    uint16_t rejected; /* EcuStatus.RejectedFrames, saturating */
    uint16_t missed;   /* EcuStatus.MissedFrames, saturating */
    uint8_t overruns;  /* EcuStatus.Overruns, saturating */
} supervisor_t;

/* recovery_periods: good periods needed in RECOVERY (raised to SUP_RECOVERY_MIN_PERIODS). */
void sup_init(supervisor_t *s, uint16_t recovery_periods);

/* One received sensor frame, after its E2E check; in_range: both signals inside the DBC range
 * (only looked at when the status is OK, OK_SOME_LOST or INITIAL). Returns true when the frame's
 * sample may be used. May switch to FAILSAFE. */
bool sup_on_frame(supervisor_t *s, e2e_status_t status, bool in_range);

/* n frames known lost from a counter gap (triggered mode). May switch to FAILSAFE. */
void sup_on_lost(supervisor_t *s, uint8_t n);

/* The bus has been silent longer than the watchdog allows (triggered mode). */
void sup_on_silence(supervisor_t *s);

/* A control step did not finish within its period. */
void sup_on_overrun(supervisor_t *s);

/* End of a control period: returns what to do with the controller. */
sup_action_t sup_on_period(supervisor_t *s, sup_period_t period);

/* FaultFlags for EcuStatus: the cause of the current fail-safe plus the events since the last
 * call; clears the events. */
uint8_t sup_take_flags(supervisor_t *s);

#endif
