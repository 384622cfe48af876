/* SysTick as the control-period tick: an interrupt every period that counts periods. */
#ifndef SYSTICK_H
#define SYSTICK_H

#include <stdbool.h>
#include <stdint.h>

/* Interrupt every period_us from the processor clock core_hz (CLKSOURCE = 1), at the highest
 * priority. false when the period is zero, not a whole number of cycles or longer than the
 * 24-bit counter. */
bool systick_start(uint32_t core_hz, uint32_t period_us);

/* Periods elapsed since systick_start (wraps at 2^32). */
uint32_t systick_ticks(void);

void SysTick_Handler(void);

#endif
