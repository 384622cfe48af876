/* SysTick counts down from RVR to 0 once per period; the interrupt counts the periods. (The
 * microsecond clock is a separate free-running 32-bit timer, tim2_clock.c: deriving it from the
 * SysTick counter races with the reload, and QEMU's model even reloads before the interrupt is
 * pending.) */
#include "systick.h"

#include "cortex_m4.h"

static volatile uint32_t ticks;

bool systick_start(uint32_t core_hz, uint32_t period_us)
{
    if (core_hz % 1000000u != 0u || period_us == 0u ||
        period_us > (SYST_RVR_MAX + 1u) / (core_hz / 1000000u)) {
        return false;
    }
    ticks = 0u;
    SYST_CSR = 0u;
    SYST_RVR = period_us * (core_hz / 1000000u) - 1u;
    SYST_CVR = 0u;
    SCB_SHPR3 = (SCB_SHPR3 & 0x00FFFFFFu); /* SysTick priority 0, the highest */
    SYST_CSR = SYST_CSR_CLKSOURCE | SYST_CSR_TICKINT | SYST_CSR_ENABLE;
    return true;
}

uint32_t systick_ticks(void)
{
    return ticks;
}

void SysTick_Handler(void)
{
    ticks = ticks + 1u;
}
