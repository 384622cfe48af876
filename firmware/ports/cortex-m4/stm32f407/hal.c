/* firmware/core/hal.h on the STM32F407: time from TIM2, CAN through bxCAN1. */
#include "hal.h"
#include "bxcan.h"
#include "tim2_clock.h"

uint32_t hal_time_us(void)
{
    return tim2_clock_us();
}

bool hal_can_send(const hal_can_frame_t *frame)
{
    return bxcan_send(frame);
}

bool hal_can_receive(hal_can_frame_t *frame)
{
    return bxcan_receive(frame);
}
