/* SysTick counts down from RVR to 0 once per period; the interrupt counts the periods. */
#include "systick.h"

#include "cortex_m4.h"

static volatile uint32_t ticks;
static uint32_t cycles_per_us;
static uint32_t period_us_;

bool systick_start(uint32_t core_hz, uint32_t period_us)
{
    if (core_hz % 1000000u != 0u || period_us == 0u) {
        return false;
    }
    cycles_per_us = core_hz / 1000000u;
    if (period_us > (SYST_RVR_MAX + 1u) / cycles_per_us) {
        return false;
    }
    period_us_ = period_us;
    ticks = 0u;
    SYST_CSR = 0u;
    SYST_RVR = period_us * cycles_per_us - 1u;
    SYST_CVR = 0u;
    SCB_SHPR3 = (SCB_SHPR3 & 0x00FFFFFFu);   /* SysTick at the highest priority, 0 */
    SYST_CSR = SYST_CSR_CLKSOURCE | SYST_CSR_TICKINT | SYST_CSR_ENABLE;
    return true;
}

uint32_t systick_ticks(void)
{
    return ticks;
}

uint32_t systick_time_us(void)
{
    uint32_t before, periods, counter;
    /* The counter may have reloaded while its interrupt is still pending (we run at or above its
     * priority, or it is about to preempt): then one more period has begun and the counter is
     * re-read after the reload. Re-run when the interrupt did run in between. */
    do {
        before = ticks;
        periods = before;
        counter = SYST_CVR;
        if ((SCB_ICSR & SCB_ICSR_PENDSTSET) != 0u) {
            periods = before + 1u;
            counter = SYST_CVR;
        }
    } while (ticks != before);
    return periods * period_us_ + (SYST_RVR - counter) / cycles_per_us;
}

void SysTick_Handler(void)
{
    ticks = ticks + 1u;
}
