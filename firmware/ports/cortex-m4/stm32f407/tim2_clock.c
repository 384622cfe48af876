/* TIM2 (RM0090 chapter 18): PSC divides the kernel clock to 1 MHz, ARR = 2^32 - 1 so the counter
 * wraps modulo 2^32; an update event (EGR.UG) loads the prescaler at once. */
#include "tim2_clock.h"

#include "stm32f407.h"

bool tim2_clock_start(uint32_t timer_clock_hz)
{
    if (timer_clock_hz % 1000000u != 0u || timer_clock_hz == 0u ||
        timer_clock_hz / 1000000u > 65536u) {
        return false;
    }
    RCC_APB1ENR |= RCC_APB1ENR_TIM2EN;
    cm4_dsb_isb();
    TIM2_CR1 = 0u;
    TIM2_PSC = timer_clock_hz / 1000000u - 1u;
    TIM2_ARR = 0xFFFFFFFFu;
    TIM2_CNT = 0u;
    TIM2_EGR = TIM_EGR_UG;
    TIM2_CR1 = TIM_CR1_CEN;
    return true;
}

uint32_t tim2_clock_us(void)
{
    return TIM2_CNT;
}
