/* Checks of the port's own target code on QEMU mps2-an386 (Cortex-M4F), reported through
 * semihosting like the cross-test harness: startup (.data copied, .bss zeroed, FPU enabled,
 * VTOR at the table) and the SysTick tick (systick.c) with real interrupts. Run it with
 * -icount shift=0. Ends with "N passed, N failed"; the exit status is the number failed (capped). */
#include <stdbool.h>
#include <stdint.h>

#include "cortex_m4.h"
#include "semihosting.h"
#include "systick.h"

#define MPS2_CORE_HZ 25000000u /* AN386 system clock, which drives SysTick's CLKSOURCE = 1 */
#define PERIOD_US    1000u
#define TICKS_WANTED 50u
#define SPIN_LIMIT   20000000u

extern const uintptr_t core_vectors[16];

static int32_t console;
static unsigned passed, failed;

static void print(const char *text)
{
    sh_print(console, text);
}

static void check(bool ok, const char *what)
{
    print(ok ? "ok   " : "FAIL ");
    print(what);
    print("\n");
    if (ok) {
        ++passed;
    } else {
        ++failed;
    }
}

static uint32_t initialised = 0x12345678u; /* .data */
static uint32_t zeroed;                    /* .bss */

int main(void)
{
    console = sh_open(":tt", SH_MODE_WRITE_BINARY);

    check(initialised == 0x12345678u && zeroed == 0u, "startup: .data copied, .bss zeroed");
    check(SCB_VTOR == (uint32_t)(uintptr_t)core_vectors, "startup: VTOR points at the vectors");

    /* CP10/CP11 full access and a single-precision multiply on the FPU (a UsageFault, reported
     * by the harness's fault handler, if startup had left it off). */
    volatile float a = 1.5f, b = 2.25f;
    const float product = a * b;
    check((SCB_CPACR & CPACR_CP10_CP11_FULL) == CPACR_CP10_CP11_FULL && product == 3.375f,
          "startup: FPU enabled (CPACR CP10/CP11, vmul.f32 runs)");

    check(!systick_start(MPS2_CORE_HZ, 0u) && !systick_start(MPS2_CORE_HZ, 700000u) &&
              !systick_start(25000001u, PERIOD_US),
          "systick: rejects a zero, too long (> 24 bits) or fractional-MHz period");
    const bool started = systick_start(MPS2_CORE_HZ, PERIOD_US);
    check(started && SYST_RVR == MPS2_CORE_HZ / 1000000u * PERIOD_US - 1u,
          "systick: reload = cycles per period - 1");

    check((SCB_SHPR3 >> 24) == 0u, "systick: exception priority 0 (above the CAN interrupt)");

    /* With -icount shift=0 one instruction is 1 ns of virtual time, so the run is deterministic:
     * the interrupt must count 50 periods within a bounded spin. */
    uint32_t spins = 0;
    while (systick_ticks() < TICKS_WANTED && spins < SPIN_LIMIT) {
        ++spins;
    }
    check(systick_ticks() >= TICKS_WANTED, "systick: the interrupt counts periods");
    print("  ");
    sh_print_uint(console, systick_ticks());
    print(" periods in ");
    sh_print_uint(console, spins);
    print(" spins\n");

    sh_print_uint(console, passed);
    print(" passed, ");
    sh_print_uint(console, failed);
    print(" failed\n");
    sh_exit(failed > 100u ? 100 : (int32_t)failed);
}
