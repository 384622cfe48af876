/* PLL: VCO in = HSE / M = 1 MHz, VCO = x N = 336 MHz, SYSCLK = / P = 168 MHz, USB = / Q = 48 MHz.
 * Voltage scale 1 (the STM32F407's reset value) allows 168 MHz; at 2.7..3.6 V that needs 5 flash
 * wait states (RM0090 table 10). */
#include "clock.h"

#include "stm32f407.h"

#define PLL_M       8u
#define PLL_N       336u
#define PLL_P_DIV2  0u /* PLLP field 00: divide by 2 */
#define PLL_Q       7u
#define READY_POLLS 100000u

typedef char clock_core_is_pll[CLOCK_HSE_HZ / PLL_M * PLL_N / 2u == CLOCK_CORE_HZ ? 1 : -1];

static bool wait_set(volatile uint32_t *reg, uint32_t mask, uint32_t value)
{
    for (uint32_t polls = 0; polls < READY_POLLS; ++polls) {
        if ((*reg & mask) == value) {
            return true;
        }
    }
    return false;
}

bool clock_init(void)
{
    RCC_CR |= RCC_CR_HSEON;
    if (!wait_set(&RCC_CR, RCC_CR_HSERDY, RCC_CR_HSERDY)) {
        return false;
    }
    RCC_PLLCFGR = PLL_M | PLL_N << 6 | PLL_P_DIV2 << 16 | RCC_PLLCFGR_SRC_HSE | PLL_Q << 24;
    RCC_CR |= RCC_CR_PLLON;
    if (!wait_set(&RCC_CR, RCC_CR_PLLRDY, RCC_CR_PLLRDY)) {
        return false;
    }
    FLASH_ACR = FLASH_ACR_LATENCY_5WS | FLASH_ACR_PRFTEN | FLASH_ACR_ICEN | FLASH_ACR_DCEN;
    RCC_CFGR = RCC_CFGR_PPRE1_DIV4 | RCC_CFGR_PPRE2_DIV2 | RCC_CFGR_SW_PLL;
    return wait_set(&RCC_CFGR, RCC_CFGR_SWS_MASK, RCC_CFGR_SWS_PLL);
}
