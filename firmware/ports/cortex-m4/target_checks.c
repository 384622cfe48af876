/* Checks of the port's own target code on QEMU mps2-an386 (Cortex-M4F), reported through
 * semihosting like the cross-test harness: startup (.data copied, .bss zeroed, FPU enabled,
 * VTOR at the table) and the SysTick tick and microsecond clock (systick.c) with real
 * interrupts. Ends with "N passed, N failed"; the exit status is the number failed (capped). */
#include <stdbool.h>
#include <stdint.h>

#include "cortex_m4.h"
#include "semihosting.h"
#include "systick.h"

#define MPS2_CORE_HZ 25000000u   /* AN386 system clock, which drives SysTick's CLKSOURCE = 1 */
#define PERIOD_US 1000u
#define TICKS_WANTED 50u
#define SPIN_LIMIT 20000000u

extern const uintptr_t core_vectors[16];

static int32_t console;
static unsigned passed, failed;

static void print(const char *text)
{
    size_t n = 0;
    while (text[n] != '\0') {
        ++n;
    }
    (void)sh_write(console, text, n);
}

static void print_uint(uint32_t value)
{
    char digits[11];
    unsigned n = 0;
    do {
        digits[n++] = (char)('0' + (int)(value % 10u));
        value /= 10u;
    } while (value != 0u);
    while (n > 0u) {
        const char c[2] = {digits[--n], '\0'};
        print(c);
    }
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

static uint32_t initialised = 0x12345678u;   /* .data */
static uint32_t zeroed;                      /* .bss */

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

    /* Read the clock as fast as possible across many periods: it never goes back, never jumps
     * by more than a period, and agrees with the tick count. */
    uint32_t previous = systick_time_us();
    uint32_t reads = 0, backwards = 0, jumps = 0, disagreements = 0;
    while (systick_ticks() < TICKS_WANTED && reads < SPIN_LIMIT) {
        const uint32_t now = systick_time_us();
        const uint32_t ticks = systick_ticks();
        const uint32_t step = now - previous;
        if (step > UINT32_MAX / 2u) {
            ++backwards;
        } else if (step > PERIOD_US) {
            ++jumps;
        }
        /* now was read before ticks: now / T is ticks, or ticks - 1 if a tick came in between. */
        if (now / PERIOD_US != ticks && now / PERIOD_US + 1u != ticks) {
            ++disagreements;
        }
        previous = now;
        ++reads;
    }
    check(systick_ticks() >= TICKS_WANTED, "systick: the interrupt counts periods");
    check(backwards == 0u, "systick: time_us never goes backwards");
    check(jumps == 0u, "systick: time_us never jumps by more than a period");
    check(disagreements == 0u, "systick: time_us / period agrees with the tick count");
    print("  ");
    print_uint(reads);
    print(" clock reads over ");
    print_uint(systick_ticks());
    print(" periods\n");

    print_uint(passed);
    print(" passed, ");
    print_uint(failed);
    print(" failed\n");
    sh_exit(failed > 100u ? 100 : (int32_t)failed);
}

void HardFault_Handler(void)
{
    print("FAIL HardFault\n");
    sh_exit(70);
}

void UsageFault_Handler(void)
{
    print("FAIL UsageFault (FPU off?)\n");
    sh_exit(70);
}
