#define _DEFAULT_SOURCE /* if_nametoindex, struct ifreq */

#include "socketcan.h"

#include <errno.h>
#include <fcntl.h>
#include <linux/can.h>
#include <linux/can/raw.h>
#include <net/if.h>
#include <net/if_arp.h>
#include <stdio.h>
#include <string.h>
#include <sys/ioctl.h>
#include <sys/socket.h>
#include <time.h>
#include <unistd.h>

#include "hal.h"

static int can_fd = -1;

/* Interface flags and hardware type through any socket (works without SocketCAN in the kernel). */
static int query_interface(const char *iface, short *flags, unsigned short *hw_type)
{
    const int fd = socket(AF_UNIX, SOCK_DGRAM, 0);
    if (fd < 0) {
        return -1;
    }
    struct ifreq req;
    memset(&req, 0, sizeof req);
    strncpy(req.ifr_name, iface, IFNAMSIZ - 1);
    int rc = ioctl(fd, SIOCGIFFLAGS, &req);
    *flags = req.ifr_flags;
    if (rc == 0) {
        rc = ioctl(fd, SIOCGIFHWADDR, &req);
        *hw_type = req.ifr_hwaddr.sa_family;
    }
    const int saved = errno;
    close(fd);
    errno = saved;
    return rc;
}

int socketcan_open(const char *iface, unsigned rx_id, char *err, size_t err_len)
{
    const unsigned index = if_nametoindex(iface);
    if (index == 0u) {
        snprintf(err, err_len,
                 "interface %s does not exist (create it: ip link add dev %s type vcan)", iface,
                 iface);
        return -1;
    }
    short flags = 0;
    unsigned short hw_type = 0;
    if (query_interface(iface, &flags, &hw_type) != 0) {
        snprintf(err, err_len, "interface %s: cannot read its state: %s", iface, strerror(errno));
        return -1;
    }
    if (hw_type != ARPHRD_CAN) {
        snprintf(err, err_len, "interface %s is not a CAN interface (link type %u)", iface,
                 hw_type);
        return -1;
    }
    if ((flags & IFF_UP) == 0) {
        snprintf(err, err_len, "interface %s is down (bring it up: ip link set up %s)", iface,
                 iface);
        return -1;
    }
    const int fd = socket(PF_CAN, SOCK_RAW, CAN_RAW);
    if (fd < 0) {
        snprintf(err, err_len,
                 "interface %s: cannot open a CAN_RAW socket (is SocketCAN in this "
                 "kernel?): %s",
                 iface, strerror(errno));
        return -1;
    }
    /* Only standard-ID data frames with rx_id: extended and remote frames do not match the mask. */
    const struct can_filter filter = {rx_id, CAN_SFF_MASK | CAN_EFF_FLAG | CAN_RTR_FLAG};
    struct sockaddr_can addr;
    memset(&addr, 0, sizeof addr);
    addr.can_family = AF_CAN;
    addr.can_ifindex = (int)index;
    const int fd_flags = fcntl(fd, F_GETFL);
    if (setsockopt(fd, SOL_CAN_RAW, CAN_RAW_FILTER, &filter, sizeof filter) != 0 ||
        bind(fd, (struct sockaddr *)&addr, sizeof addr) != 0 || fd_flags < 0 ||
        fcntl(fd, F_SETFL, fd_flags | O_NONBLOCK) != 0) {
        snprintf(err, err_len, "interface %s: cannot set up the CAN socket: %s", iface,
                 strerror(errno));
        close(fd);
        return -1;
    }
    can_fd = fd;
    return fd;
}

uint32_t hal_time_us(void)
{
    struct timespec now;
    clock_gettime(CLOCK_MONOTONIC, &now);
    return (uint32_t)((uint64_t)now.tv_sec * 1000000u + (uint64_t)now.tv_nsec / 1000u);
}

bool hal_can_send(const hal_can_frame_t *frame)
{
    struct can_frame out;
    memset(&out, 0, sizeof out);
    out.can_id = frame->id & CAN_SFF_MASK;
    out.can_dlc = (frame->len > CAN_MAX_DLEN) ? CAN_MAX_DLEN : frame->len;
    memcpy(out.data, frame->data, out.can_dlc);
    return write(can_fd, &out, sizeof out) == (ssize_t)sizeof out;
}

bool hal_can_receive(hal_can_frame_t *frame)
{
    struct can_frame in;
    if (read(can_fd, &in, sizeof in) != (ssize_t)sizeof in) {
        return false;
    }
    frame->id = in.can_id & CAN_SFF_MASK;
    frame->len = (in.can_dlc > CAN_MAX_DLEN) ? CAN_MAX_DLEN : in.can_dlc;
    memset(frame->data, 0, sizeof frame->data);
    memcpy(frame->data, in.data, frame->len);
    return true;
}
