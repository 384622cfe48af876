/* Workload for `make bench-firmware`: ctrl_step, sched_step (the load-scheduled tables, steady:
 * the inputs keep the estimate inside the initial band), ecu_on_frame (triggered) and ecu_on_tick
 * (periodic) with the generated tables on the mock HAL, run under callgrind, which counts the
 * instructions inside each call. Writes the table dimensions and call counts to argv[1] (JSON). */
#include <stdio.h>

#include "controller_schedule.h"
#include "controller_tables.h"
#include "ecu.h"
#include "frames.h"
#include "mock_hal.h"

#define STEPS 2000u

/* A deterministic, in-range sensor history (a few centimetres, a few m/s^2). */
static void inputs(unsigned k, int16_t *defl, int16_t *acc)
{
    *defl = (int16_t)((int)((k * 7919u) % 6001u) - 3000);
    *acc = (int16_t)((int)((k * 104729u) % 8001u) - 4000);
}

int main(int argc, char **argv)
{
    if (argc != 2) {
        fputs("usage: fw-bench META.json\n", stderr);
        return 2;
    }
    ctrl_state_t state;
    ctrl_reset(&state);
    int64_t checksum = 0;
    for (unsigned k = 0; k < STEPS; ++k) {
        int16_t defl, acc;
        inputs(k, &defl, &acc);
        const int32_t y[2] = {defl, acc};
        checksum += ctrl_step(&state, &ctrl_tables, y);
    }

    static sched_state_t sched;
    sched_start(&sched, &ctrl_schedule);
    for (unsigned k = 0; k < STEPS; ++k) {
        int16_t defl, acc;
        inputs(k, &defl, &acc);
        const int32_t y[2] = {defl, acc};
        checksum += sched_step(&sched, &ctrl_schedule, y);
    }
    if (sched.phase != SCHED_STEADY || sched.active != ctrl_schedule.initial) {
        fputs("fw-bench: the schedule switched: sched_step is not measured steady\n", stderr);
        return 1;
    }

    static ecu_t ecu;
    const ecu_run_mode_t modes[2] = {ECU_TRIGGERED, ECU_PERIODIC};
    for (unsigned m = 0; m < 2u; ++m) {
        mock_hal_reset();
        const ecu_config_t config = {modes[m], CTRL_SAMPLE_PERIOD_US, 1000000u};
        if (!ecu_init(&ecu, &ctrl_tables, &config)) {
            fputs("fw-bench: the generated tables are invalid\n", stderr);
            return 1;
        }
        for (unsigned k = 0; k < STEPS; ++k) {
            int16_t defl, acc;
            inputs(k, &defl, &acc);
            const hal_can_frame_t frame = sensor_frame((uint8_t)(k % 15u), defl, acc);
            mock_tx_clear();
            if (modes[m] == ECU_TRIGGERED) {
                ecu_on_frame(&ecu, &frame);
            } else {
                (void)mock_rx_push(&frame);
                mock_advance(CTRL_SAMPLE_PERIOD_US);
                ecu_on_tick(&ecu);
            }
        }
        if (ecu.sup.mode != SUP_ACTIVE || ecu.sup.rejected != 0u) {
            fputs("fw-bench: the ECU left ACTIVE: the workload is not the normal path\n", stderr);
            return 1;
        }
    }

    FILE *meta = fopen(argv[1], "w");
    if (meta == NULL) {
        perror(argv[1]);
        return 1;
    }
    fprintf(meta, "{\"nx\": %u, \"ny\": %u, \"steps_per_function\": %u, \"checksum\": %lld}\n",
            ctrl_tables.nx, ctrl_tables.ny, STEPS, (long long)checksum);
    return fclose(meta) == 0 ? 0 : 1;
}
