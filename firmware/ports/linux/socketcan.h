/* SocketCAN side of the Linux port: opening the interface and the HAL functions over it. */
#ifndef SOCKETCAN_H
#define SOCKETCAN_H

#include <stddef.h>

/* Open a non-blocking CAN_RAW socket on iface whose kernel filter passes only the standard-ID
 * frame rx_id. Returns the descriptor, which the HAL then uses, or -1 with a message naming the
 * interface in err (missing, not CAN, down, or no SocketCAN in the kernel). */
int socketcan_open(const char *iface, unsigned rx_id, char *err, size_t err_len);

#endif
