/* Host tests of the register-free half of the bxCAN driver (firmware/ports/cortex-m4/stm32f407/
 * bxcan_codec.c): bit timing against RM0090's formula and hand-computed BTR values, and the
 * mailbox word layout on plain memory. Ends with "N passed, N failed"; exit status 1 on failure. */
#include <stdio.h>
#include <string.h>

#include "bxcan.h"

static int passed, failed, current_failures;

#define CHECK_EQ(actual, expected)                                                                 \
    do {                                                                                           \
        const unsigned long long actual_ = (unsigned long long)(actual);                           \
        const unsigned long long expected_ = (unsigned long long)(expected);                       \
        if (actual_ != expected_) {                                                                \
            ++current_failures;                                                                    \
            printf("  %s:%d: %s == %s: got 0x%llx, want 0x%llx\n", __FILE__, __LINE__, #actual,    \
                   #expected, actual_, expected_);                                                 \
        }                                                                                          \
    } while (0)

static void run(const char *name, void (*test)(void))
{
    current_failures = 0;
    test();
    if (current_failures == 0) {
        ++passed;
        printf("ok   %s\n", name);
    } else {
        ++failed;
        printf("FAIL %s (%d failed checks)\n", name, current_failures);
    }
}

/* bit rate = pclk / (brp * (1 + ts1 + ts2)), RM0090 32.7.7 */
static unsigned long rate_of(uint32_t pclk_hz, const bxcan_timing_t *t)
{
    return pclk_hz / ((unsigned long)t->brp * (1u + t->ts1 + t->ts2));
}

static void test_timing_1mbit_at_42mhz(void)
{
    bxcan_timing_t t;
    CHECK_EQ(bxcan_bit_timing(42000000u, 1000000u, &t), 1);
    /* 42 clocks per bit: 14 tq of 3 clocks, sample point 12/14 (21 tq cannot beat 17/21). */
    CHECK_EQ(t.brp, 3);
    CHECK_EQ(t.ts1, 11);
    CHECK_EQ(t.ts2, 2);
    CHECK_EQ(t.sjw, 2);
    CHECK_EQ(t.sample_permille, 857);
    CHECK_EQ(rate_of(42000000u, &t), 1000000u);
    CHECK_EQ(bxcan_btr(&t), 0x011A0002u);
}

static void test_timing_500k_and_125k(void)
{
    bxcan_timing_t t;
    CHECK_EQ(bxcan_bit_timing(42000000u, 500000u, &t), 1);
    CHECK_EQ(rate_of(42000000u, &t), 500000u);
    CHECK_EQ(t.brp, 6);
    CHECK_EQ(t.sample_permille, 857);
    CHECK_EQ(bxcan_bit_timing(42000000u, 125000u, &t), 1);
    CHECK_EQ(rate_of(42000000u, &t), 125000u);
    CHECK_EQ(t.sample_permille, 875); /* 16 tq, 14/16 exactly */
    CHECK_EQ(1u + t.ts1 + t.ts2, 16u);
}

static void test_timing_impossible(void)
{
    bxcan_timing_t t;
    CHECK_EQ(bxcan_bit_timing(42000000u, 0u, &t), 0);
    CHECK_EQ(bxcan_bit_timing(42000000u, 33000u, &t), 0);   /* 1272.7 clocks per bit */
    CHECK_EQ(bxcan_bit_timing(42000000u, 6000000u, &t), 0); /* 7 clocks: under 8 tq */
}

static void test_mailbox_layout(void)
{
    bxcan_mailbox_t box;
    hal_can_frame_t in = {0x200u, 8u, {0x11, 0x22, 0x33, 0x44, 0x55, 0x66, 0x77, 0x88}};
    memset(&box, 0xA5, sizeof box);
    bxcan_fill_mailbox(&box, &in);
    CHECK_EQ(box.IR, 0x200u << 21); /* STID, IDE = RTR = TXRQ = 0 */
    CHECK_EQ(box.DTR, 8u);
    CHECK_EQ(box.DLR, 0x44332211u);
    CHECK_EQ(box.DHR, 0x88776655u);

    const hal_can_frame_t short_frame = {0x7FFu, 3u, {1, 2, 3, 4, 5, 6, 7, 8}};
    bxcan_fill_mailbox(&box, &short_frame);
    CHECK_EQ(box.IR, 0xFFE00000u);
    CHECK_EQ(box.DTR, 3u);
    CHECK_EQ(box.DLR, 0x00030201u); /* bytes past the length are sent as zero */
    CHECK_EQ(box.DHR, 0u);
}

static void test_mailbox_read(void)
{
    bxcan_mailbox_t box;
    hal_can_frame_t out;
    box.IR = 0x100u << 21 | 0x2u; /* bits below the STID (RTR here) are not the ID */
    box.DTR = 0x0300u | 8u;       /* FMI 3 */
    box.DLR = 0x04030201u;
    box.DHR = 0x08070605u;
    bxcan_read_mailbox(&box, &out);
    CHECK_EQ(out.id, 0x100u);
    CHECK_EQ(out.len, 8u);
    for (unsigned i = 0; i < 8u; ++i) {
        CHECK_EQ(out.data[i], i + 1u);
    }
    box.DTR = 12u; /* DLC 9..15 carry 8 bytes */
    bxcan_read_mailbox(&box, &out);
    CHECK_EQ(out.len, 8u);
}

int main(void)
{
    run("bxcan timing 1 Mbit/s at 42 MHz", test_timing_1mbit_at_42mhz);
    run("bxcan timing 500 kbit/s and 125 kbit/s", test_timing_500k_and_125k);
    run("bxcan timing impossible rates rejected", test_timing_impossible);
    run("bxcan TX mailbox layout", test_mailbox_layout);
    run("bxcan RX mailbox read", test_mailbox_read);
    printf("%d passed, %d failed\n", passed, failed);
    return failed == 0 ? 0 : 1;
}
