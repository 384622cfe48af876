/* The suspension ECU on an STM32F407: clocks, TIM2 as the microsecond clock, SysTick at
 * CTRL_SAMPLE_PERIOD_US, bxCAN1 at ECU_CAN_BITRATE accepting only SensorFrame, then the core's
 * main loop in the mode chosen at build time (ECU_RUN_PERIODIC = 0: triggered, one step per
 * SensorFrame; 1: periodic, one step per SysTick). All control work runs in thread mode; the
 * interrupts only count ticks and queue frames. */
#include <stdbool.h>
#include <stdint.h>

#include "bxcan.h"
#include "clock.h"
#include "controller_tables.h"
#include "cortex_m4.h"
#include "ecu.h"
#include "suspension.h"
#include "systick.h"
#include "tim2_clock.h"

#ifndef ECU_CAN_BITRATE
#define ECU_CAN_BITRATE 1000000u
#endif
#ifndef ECU_RUN_PERIODIC
#define ECU_RUN_PERIODIC 0
#endif

/* The bit rate must be an exact 8..25 quanta of at most 1024 APB1 clocks each (bxcan_bit_timing
 * searches the same space at run time; failing here beats a silent ECU). */
#if ECU_CAN_BITRATE == 0 || CLOCK_APB1_HZ % ECU_CAN_BITRATE != 0
#error "ECU_CAN_BITRATE (make M4_CAN_BITRATE): must divide the 42 MHz APB1 clock"
#endif
#define CLOCKS_PER_BIT (CLOCK_APB1_HZ / ECU_CAN_BITRATE)
#define QUANTA_FIT(n)  (CLOCKS_PER_BIT % (n) == 0 && CLOCKS_PER_BIT / (n) <= 1024)
#if !(QUANTA_FIT(8) || QUANTA_FIT(9) || QUANTA_FIT(10) || QUANTA_FIT(11) || QUANTA_FIT(12) ||      \
      QUANTA_FIT(13) || QUANTA_FIT(14) || QUANTA_FIT(15) || QUANTA_FIT(16) || QUANTA_FIT(17) ||    \
      QUANTA_FIT(18) || QUANTA_FIT(19) || QUANTA_FIT(20) || QUANTA_FIT(21) || QUANTA_FIT(22) ||    \
      QUANTA_FIT(23) || QUANTA_FIT(24) || QUANTA_FIT(25))
#error "ECU_CAN_BITRATE (make M4_CAN_BITRATE): no bit timing of 8..25 quanta fits 42 MHz APB1"
#endif
/* Triggered mode: bus silence that trips the core's watchdog. On a real bus the sender sends every
 * period, so 3 missing frames are the supervisor's 3 periods without a sample (SUP_MISSING_LIMIT);
 * SysTick wakes the loop every period, so ecu_on_idle() then ramps the force on its own, one
 * period per tick (the Linux port's 2 s default allows for a lock-step bench that pauses). */
#ifndef ECU_SILENCE_TIMEOUT_US
#define ECU_SILENCE_TIMEOUT_US (SUP_MISSING_LIMIT * CTRL_SAMPLE_PERIOD_US)
#endif

static ecu_t ecu;

/* Sleeps until an interrupt unless one has already made work: PRIMASK holds the interrupt off
 * between the check and WFI, and WFI still wakes on it. */
static void sleep_unless(bool (*has_work)(void))
{
    const uint32_t primask = cm4_irq_save();
    if (!has_work()) {
        cm4_wait_for_interrupt();
    }
    cm4_irq_restore(primask);
}

#if ECU_RUN_PERIODIC
static uint32_t ticks_done;

static bool tick_pending(void)
{
    return systick_ticks() != ticks_done;
}

static void run(void)
{
    for (;;) {
        sleep_unless(tick_pending);
        if (tick_pending()) {
            /* A late step is detected and counted by the core from hal_time_us(); the missed
             * ticks are skipped, not run back to back. */
            ticks_done = systick_ticks();
            ecu_on_tick(&ecu);
        }
    }
}
#else
static hal_can_frame_t frame;
static bool frame_held;

static bool frame_pending(void)
{
    return frame_held || (frame_held = bxcan_receive(&frame));
}

static void run(void)
{
    for (;;) {
        sleep_unless(frame_pending);
        if (frame_pending()) {
            frame_held = false;
            ecu_on_frame(&ecu, &frame);
        } else {
            ecu_on_idle(&ecu);
        }
    }
}
#endif

int main(void)
{
    static const ecu_config_t config = {ECU_RUN_PERIODIC ? ECU_PERIODIC : ECU_TRIGGERED,
                                        CTRL_SAMPLE_PERIOD_US, ECU_SILENCE_TIMEOUT_US};

    /* Without its clock, timing or bus the ECU must not command force: it stays silent, and the
     * actuator's own loss-of-command timeout takes it to passive. */
    if (!clock_init() || !tim2_clock_start(CLOCK_APB1_TIMER_HZ) ||
        !systick_start(CLOCK_CORE_HZ, CTRL_SAMPLE_PERIOD_US) ||
        !bxcan_init(CLOCK_APB1_HZ, ECU_CAN_BITRATE, SUSPENSION_SENSOR_FRAME_FRAME_ID) ||
        !ecu_init(&ecu, &ctrl_tables, &config)) {
        for (;;) {
            cm4_wait_for_interrupt();
        }
    }
    run();
    return 0;
}
