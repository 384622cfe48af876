/* SysTick as the control-period tick and the microsecond clock of the HAL. */
#ifndef SYSTICK_H
#define SYSTICK_H

#include <stdbool.h>
#include <stdint.h>

/* Interrupt every period_us from the processor clock core_hz (CLKSOURCE = 1). false when the
 * period is not a whole number of cycles per microsecond or does not fit the 24-bit counter. */
bool systick_start(uint32_t core_hz, uint32_t period_us);

/* Periods elapsed since systick_start (wraps at 2^32). */
uint32_t systick_ticks(void);

/* Microseconds since systick_start, wrapping at 2^32: whole periods plus the counter's progress
 * in the current one. Call from thread mode or handlers below SysTick's priority. */
uint32_t systick_time_us(void);

void SysTick_Handler(void);

#endif
