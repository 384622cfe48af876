/* bxCAN1 driver, see bxcan.h. The RX queue is single producer (the FIFO-0 interrupt) and single
 * consumer (thread mode); 32-bit aligned loads and stores are atomic on the Cortex-M4, and the
 * barriers order the slot write before the index that publishes it. */
#include "bxcan.h"

#include <stddef.h>

/* Offsets of the register block against RM0090 table 184 (C99 has no static_assert). */
typedef char bxcan_btr_at_0x01c[offsetof(bxcan_regs_t, BTR) == 0x01Cu ? 1 : -1];
typedef char bxcan_tx_at_0x180[offsetof(bxcan_regs_t, tx) == 0x180u ? 1 : -1];
typedef char bxcan_fifo_at_0x1b0[offsetof(bxcan_regs_t, rx_fifo) == 0x1B0u ? 1 : -1];
typedef char bxcan_fmr_at_0x200[offsetof(bxcan_regs_t, FMR) == 0x200u ? 1 : -1];
typedef char bxcan_fa1r_at_0x21c[offsetof(bxcan_regs_t, FA1R) == 0x21Cu ? 1 : -1];
typedef char bxcan_bank_at_0x240[offsetof(bxcan_regs_t, bank) == 0x240u ? 1 : -1];

#define MODE_CHANGE_POLLS 1000000u /* > 11 bit times at 10 kbit/s from a 168 MHz core */
#define STD_ID_MAX        0x7FFu
#define CAN1_RX0_PRIORITY 0x40u /* below SysTick (0x00): a burst never delays the tick */
#define PD0_PD1_MASK      0x0Fu

static hal_can_frame_t rx_queue[BXCAN_RX_QUEUE_LEN];
static volatile uint32_t rx_head; /* written by the interrupt */
static volatile uint32_t rx_tail; /* written by the consumer */
volatile bxcan_stats_t bxcan_rx_stats;

static bool wait_msr(uint32_t mask, uint32_t value)
{
    for (uint32_t polls = 0; polls < MODE_CHANGE_POLLS; ++polls) {
        if ((CAN1->MSR & mask) == value) {
            return true;
        }
    }
    return false;
}

bool bxcan_init(uint32_t pclk_hz, uint32_t bitrate, uint16_t accept_id)
{
    bxcan_timing_t timing;
    if (!bxcan_bit_timing(pclk_hz, bitrate, &timing) || accept_id > STD_ID_MAX) {
        return false;
    }

    RCC_AHB1ENR |= RCC_AHB1ENR_GPIODEN;
    RCC_APB1ENR |= RCC_APB1ENR_CAN1EN;
    cm4_dsb_isb();

    /* PD0 = CAN1_RX, PD1 = CAN1_TX: alternate function 9, high speed, pull-up on RX so an open
     * bus reads recessive. */
    GPIOD_MODER = (GPIOD_MODER & ~PD0_PD1_MASK) | 0x0Au;
    GPIOD_OSPEEDR |= PD0_PD1_MASK;
    GPIOD_PUPDR = (GPIOD_PUPDR & ~PD0_PD1_MASK) | 0x01u;
    GPIOD_AFRL = (GPIOD_AFRL & ~0xFFu) | 0x99u;

    /* Leave sleep, enter initialisation mode. */
    CAN1->MCR = CAN_MCR_INRQ;
    if (!wait_msr(CAN_MSR_INAK | CAN_MSR_SLAK, CAN_MSR_INAK)) {
        return false;
    }
    CAN1->MCR = CAN_MCR_INRQ | CAN_MCR_ABOM | CAN_MCR_TXFP;
    CAN1->BTR = bxcan_btr(&timing);

    /* Bank 0: one 32-bit mask filter, exact STID, IDE = 0 and RTR = 0 -> FIFO 0. */
    CAN1->FMR |= CAN_FMR_FINIT;
    CAN1->FA1R &= ~1u;
    CAN1->FS1R |= 1u;
    CAN1->FM1R &= ~1u;
    CAN1->FFA1R &= ~1u;
    CAN1->bank[0].R1 = (uint32_t)accept_id << CAN_IR_STID_SHIFT;
    CAN1->bank[0].R2 = STD_ID_MAX << CAN_IR_STID_SHIFT | CAN_IR_IDE | CAN_IR_RTR;
    CAN1->FA1R |= 1u;
    CAN1->FMR &= ~CAN_FMR_FINIT;

    rx_head = rx_tail = 0u;
    CAN1->IER = CAN_IER_FMPIE0;
    cm4_enable_irq(CAN1_RX0_IRQN, CAN1_RX0_PRIORITY);

    /* Normal mode once the controller has seen 11 recessive bits. */
    CAN1->MCR &= ~CAN_MCR_INRQ;
    return wait_msr(CAN_MSR_INAK, 0u);
}

bool bxcan_send(const hal_can_frame_t *frame)
{
    const uint32_t tsr = CAN1->TSR;
    if (frame->id > STD_ID_MAX || frame->len > 8u || (tsr & CAN_TSR_TME_ALL) == 0u) {
        return false;
    }
    /* CODE: the number of an empty mailbox when at least one is empty. */
    bxcan_mailbox_t *box = &CAN1->tx[(tsr >> CAN_TSR_CODE_SHIFT) & 3u];
    bxcan_fill_mailbox(box, frame);
    box->IR |= CAN_IR_TXRQ;
    return true;
}

bool bxcan_receive(hal_can_frame_t *frame)
{
    const uint32_t tail = rx_tail;
    if (tail == rx_head) {
        return false;
    }
    __asm__ volatile("dmb" ::: "memory");
    *frame = rx_queue[tail % BXCAN_RX_QUEUE_LEN];
    __asm__ volatile("dmb" ::: "memory");
    rx_tail = tail + 1u;
    return true;
}

/* Empties FIFO 0 (up to three frames) into the queue; a full queue drops the newest frame so
 * the consumer sees an intact, counted gap rather than silently reordered data. */
void CAN1_RX0_IRQHandler(void)
{
    if ((CAN1->RF0R & CAN_RF0R_FOVR0) != 0u) {
        bxcan_rx_stats.rx_fifo_overruns = bxcan_rx_stats.rx_fifo_overruns + 1u;
        CAN1->RF0R = CAN_RF0R_FOVR0;
    }
    while ((CAN1->RF0R & CAN_RF0R_FMP0) != 0u) {
        const uint32_t head = rx_head;
        if (head - rx_tail < BXCAN_RX_QUEUE_LEN) {
            bxcan_read_mailbox(&CAN1->rx_fifo[0], &rx_queue[head % BXCAN_RX_QUEUE_LEN]);
            __asm__ volatile("dmb" ::: "memory");
            rx_head = head + 1u;
        } else {
            bxcan_rx_stats.rx_queue_overflows = bxcan_rx_stats.rx_queue_overflows + 1u;
        }
        CAN1->RF0R = CAN_RF0R_RFOM0;
    }
}
