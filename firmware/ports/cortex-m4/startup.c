/* Reset and exception entry for any Cortex-M4F image of this port.
 *
 * The vector table is split in two sections that the linker script places back to back at the
 * image start: `.vectors.core` (the 16 ARMv7-M system entries, here) and `.vectors.irq` (the
 * device interrupts, in the device file), so one startup serves the STM32F407 and the MPS2 image. */
#include <stdint.h>

#include "cortex_m4.h"

/* Provided by the linker script (sections.ld). */
extern uint32_t _estack;
extern uint32_t _sidata, _sdata, _edata, _sbss, _ebss;

int main(void);
void Reset_Handler(void);
void Default_Handler(void);

/* Weak so an image can take over an exception; the QEMU harness reports faults this way. */
void NMI_Handler(void) __attribute__((weak, alias("Default_Handler")));
void HardFault_Handler(void) __attribute__((weak, alias("Default_Handler")));
void MemManage_Handler(void) __attribute__((weak, alias("Default_Handler")));
void BusFault_Handler(void) __attribute__((weak, alias("Default_Handler")));
void UsageFault_Handler(void) __attribute__((weak, alias("Default_Handler")));
void SVC_Handler(void) __attribute__((weak, alias("Default_Handler")));
void DebugMon_Handler(void) __attribute__((weak, alias("Default_Handler")));
void PendSV_Handler(void) __attribute__((weak, alias("Default_Handler")));
void SysTick_Handler(void) __attribute__((weak, alias("Default_Handler")));

__attribute__((section(".vectors.core"), used)) const uintptr_t core_vectors[16] = {
    (uintptr_t)&_estack,
    (uintptr_t)Reset_Handler,
    (uintptr_t)NMI_Handler,
    (uintptr_t)HardFault_Handler,
    (uintptr_t)MemManage_Handler,
    (uintptr_t)BusFault_Handler,
    (uintptr_t)UsageFault_Handler,
    0,
    0,
    0,
    0, /* reserved */
    (uintptr_t)SVC_Handler,
    (uintptr_t)DebugMon_Handler,
    0, /* reserved */
    (uintptr_t)PendSV_Handler,
    (uintptr_t)SysTick_Handler,
};

/* Copies .data from flash, zeroes .bss, turns the FPU on and runs main.
 * The FPU comes first: with -mfloat-abi=hard the compiler may use s-registers anywhere (newlib's
 * memcpy, for one), and an FPU access while CP10/CP11 are off is a UsageFault. Lazy stacking
 * (FPCCR reset value) keeps interrupt entry cheap since the control path uses no float. */
void Reset_Handler(void)
{
    SCB_CPACR |= CPACR_CP10_CP11_FULL;
    cm4_dsb_isb();

    const uint32_t *src = &_sidata;
    for (uint32_t *dst = &_sdata; dst < &_edata; ++dst) {
        *dst = *src++;
    }
    for (uint32_t *dst = &_sbss; dst < &_ebss; ++dst) {
        *dst = 0u;
    }
    SCB_VTOR = (uint32_t)(uintptr_t)core_vectors;
    cm4_dsb_isb();

    (void)main();
    for (;;) {
        cm4_wait_for_interrupt();
    }
}

/* An unexpected exception: stop here so a debugger shows where (the ECU watchdog, if enabled by the
 * integrator, resets the part; the actuator must fail safe on loss of ForceCmd frames anyway). */
void Default_Handler(void)
{
    for (;;) {
    }
}
