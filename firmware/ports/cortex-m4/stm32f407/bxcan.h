/* bxCAN driver for CAN1 of the STM32F407 (RM0090 chapter 32): classic frames, 11-bit IDs.
 * RX: one 32-bit mask filter that passes only the data frames of one standard ID into FIFO 0; the
 * FIFO-0 interrupt moves them into a software queue that bxcan_receive() empties.
 * TX: the three mailboxes in request order (TXFP), automatic retransmission, automatic bus-off
 * recovery. Pins PD0 (CAN1_RX) and PD1 (CAN1_TX), alternate function 9. */
#ifndef BXCAN_H
#define BXCAN_H

#include <stdbool.h>
#include <stdint.h>

#include "hal.h"
#include "stm32f407.h"

#define BXCAN_RX_QUEUE_LEN 16u /* power of two */

/* Bit timing in time quanta (tq): one bit = 1 (sync) + ts1 + ts2 tq, tq = brp / f_pclk. */
typedef struct {
    uint16_t brp;             /* 1..1024 */
    uint8_t ts1;              /* 1..16 */
    uint8_t ts2;              /* 1..8 */
    uint8_t sjw;              /* 1..4 */
    uint16_t sample_permille; /* (1 + ts1) / (1 + ts1 + ts2), in 1/1000 */
} bxcan_timing_t;

typedef struct {
    uint32_t rx_queue_overflows; /* frames dropped: software queue full */
    uint32_t rx_fifo_overruns;   /* hardware FIFO 0 overran before the interrupt ran */
} bxcan_stats_t;

/* The exact timing for bitrate from pclk_hz, its sample point nearest 87.5 % (CiA 301), 8..25 tq
 * per bit. false when no prescaler divides pclk_hz into a whole number of quanta. */
bool bxcan_bit_timing(uint32_t pclk_hz, uint32_t bitrate, bxcan_timing_t *timing);

/* The BTR register value of a timing (normal mode: no loop-back, no silent mode). */
uint32_t bxcan_btr(const bxcan_timing_t *timing);

/* Clocks, pins, bit timing, the acceptance filter for accept_id, RX interrupt; leaves init mode.
 * false when the timing is impossible or the controller does not acknowledge init/normal mode
 * (no 11 recessive bits seen: transceiver unpowered, bus stuck dominant). */
bool bxcan_init(uint32_t pclk_hz, uint32_t bitrate, uint16_t accept_id);

/* Mailbox contents of a frame, TXRQ set last by the caller. */
void bxcan_fill_mailbox(bxcan_mailbox_t *box, const hal_can_frame_t *frame);

/* The frame held by an RX FIFO output mailbox. */
void bxcan_read_mailbox(const bxcan_mailbox_t *box, hal_can_frame_t *frame);

/* false: all three TX mailboxes busy, or id > 0x7FF, or len > 8. */
bool bxcan_send(const hal_can_frame_t *frame);

/* The oldest queued frame; false when none. Single consumer (thread mode). */
bool bxcan_receive(hal_can_frame_t *frame);

/* Dropped-frame counters, written by the interrupt only; the DBC has no signal for them, so they
 * are for a debugger or the integrator's diagnostics. */
extern volatile bxcan_stats_t bxcan_rx_stats;

void CAN1_RX0_IRQHandler(void);

#endif
