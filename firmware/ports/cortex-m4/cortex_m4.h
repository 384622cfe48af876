/* Cortex-M4 core registers used by the port (ARMv7-M Architecture Reference Manual, B3).
 * Only what the startup code, the SysTick tick and the interrupt setup touch. */
#ifndef CORTEX_M4_H
#define CORTEX_M4_H

#include <stdint.h>

#define REG32(addr) (*(volatile uint32_t *)(uintptr_t)(addr))

/* System Control Block */
#define SCB_VTOR             REG32(0xE000ED08u)
#define SCB_CPACR            REG32(0xE000ED88u)
#define SCB_SHPR3            REG32(0xE000ED20u) /* priorities of PendSV (bits 23:16) and SysTick (31:24) */
#define CPACR_CP10_CP11_FULL (0xFu << 20) /* full access to the FPU coprocessors */

/* SysTick (24-bit down counter) */
#define SYST_CSR           REG32(0xE000E010u)
#define SYST_RVR           REG32(0xE000E014u)
#define SYST_CVR           REG32(0xE000E018u)
#define SYST_CSR_ENABLE    (1u << 0)
#define SYST_CSR_TICKINT   (1u << 1)
#define SYST_CSR_CLKSOURCE (1u << 2) /* 1: processor clock */
#define SYST_RVR_MAX       0x00FFFFFFu

/* NVIC */
#define NVIC_ISER(n) REG32(0xE000E100u + 4u * (uint32_t)(n))
#define NVIC_IPR8(n) (*(volatile uint8_t *)(uintptr_t)(0xE000E400u + (uint32_t)(n)))

static inline void cm4_enable_irq(unsigned irq, uint8_t priority)
{
    NVIC_IPR8(irq) = priority;
    NVIC_ISER(irq >> 5) = 1u << (irq & 31u);
}

static inline void cm4_dsb_isb(void)
{
    __asm__ volatile("dsb\n\tisb" ::: "memory");
}

static inline void cm4_wait_for_interrupt(void)
{
    __asm__ volatile("wfi");
}

static inline uint32_t cm4_irq_save(void)
{
    uint32_t primask;
    __asm__ volatile("mrs %0, primask\n\tcpsid i" : "=r"(primask)::"memory");
    return primask;
}

static inline void cm4_irq_restore(uint32_t primask)
{
    __asm__ volatile("msr primask, %0" ::"r"(primask) : "memory");
}

#endif
