/* Clock tree of the ECU image: HSE 8 MHz crystal (STM32F4-Discovery) -> PLL -> SYSCLK 168 MHz;
 * AHB 168 MHz, APB1 42 MHz (bxCAN; its timers, TIM2, at 84 MHz), APB2 84 MHz. */
#ifndef STM32F407_CLOCK_H
#define STM32F407_CLOCK_H

#include <stdbool.h>

#define CLOCK_HSE_HZ        8000000u
#define CLOCK_CORE_HZ       168000000u
#define CLOCK_APB1_HZ       42000000u
#define CLOCK_APB1_TIMER_HZ (2u * CLOCK_APB1_HZ) /* APB1 prescaler 4 != 1: timers run at 2x */

/* Starts HSE and the PLL, sets 5 flash wait states and switches SYSCLK. false when HSE or the PLL
 * do not become ready (the part then stays on the 16 MHz HSI). */
bool clock_init(void);

#endif
