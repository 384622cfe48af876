#include "mock_hal.h"

static uint32_t now_us;
static uint32_t per_call_us;
static bool tx_refuse;
static hal_can_frame_t rx_queue[MOCK_QUEUE_LEN];
static size_t rx_head, rx_len;
static hal_can_frame_t tx_log[MOCK_QUEUE_LEN];
static size_t tx_total;

void mock_hal_reset(void)
{
    now_us = 0;
    per_call_us = 0;
    tx_refuse = false;
    rx_head = 0;
    rx_len = 0;
    tx_total = 0;
}

void mock_set_time(uint32_t us)
{
    now_us = us;
}
void mock_advance(uint32_t us)
{
    now_us += us;
}
void mock_set_time_per_call(uint32_t us)
{
    per_call_us = us;
}
void mock_set_tx_refuse(bool refuse)
{
    tx_refuse = refuse;
}

uint32_t hal_time_us(void)
{
    const uint32_t t = now_us;
    now_us += per_call_us;
    return t;
}

bool hal_can_send(const hal_can_frame_t *frame)
{
    if (tx_refuse) {
        return false;
    }
    tx_log[tx_total % MOCK_QUEUE_LEN] = *frame;
    ++tx_total;
    return true;
}

bool hal_can_receive(hal_can_frame_t *frame)
{
    if (rx_len == 0u) {
        return false;
    }
    *frame = rx_queue[rx_head];
    rx_head = (rx_head + 1u) % MOCK_QUEUE_LEN;
    --rx_len;
    return true;
}

bool mock_rx_push(const hal_can_frame_t *frame)
{
    if (rx_len == MOCK_QUEUE_LEN) {
        return false;
    }
    rx_queue[(rx_head + rx_len) % MOCK_QUEUE_LEN] = *frame;
    ++rx_len;
    return true;
}

size_t mock_tx_count(void)
{
    return tx_total;
}

const hal_can_frame_t *mock_tx(size_t index)
{
    const size_t first = (tx_total > MOCK_QUEUE_LEN) ? tx_total - MOCK_QUEUE_LEN : 0u;
    return &tx_log[(first + index) % MOCK_QUEUE_LEN];
}

void mock_tx_clear(void)
{
    tx_total = 0;
}
