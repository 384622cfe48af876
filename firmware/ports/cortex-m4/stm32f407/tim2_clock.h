/* hal_time_us on the STM32F407: TIM2, a 32-bit up-counter, prescaled to 1 MHz and free running,
 * so the count is the microsecond clock itself and wraps at 2^32 exactly as hal.h promises. */
#ifndef TIM2_CLOCK_H
#define TIM2_CLOCK_H

#include <stdbool.h>
#include <stdint.h>

/* timer_clock_hz: TIM2's kernel clock (2 x APB1 when the APB1 prescaler is not 1). false when it
 * is not a whole number of MHz or would need a divider above the 16-bit prescaler's 65536. */
bool tim2_clock_start(uint32_t timer_clock_hz);

/* Microseconds since tim2_clock_start, modulo 2^32. */
uint32_t tim2_clock_us(void);

#endif
