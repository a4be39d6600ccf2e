/* The controller node on a Linux SocketCAN interface: nav_node over a raw CAN socket.
 *
 *   nav_socketcan IFNAME [WINDOW_MS]
 *
 * Frames from the bus go to nav_node_rx; WINDOW_MS (default 20) after each SYNC the sync window
 * ends and nav_node_tick's frames are written back. The parameters come from nav_params.h,
 * generated from configs/blurnav.toml by tools.firmware.params_header. Exit 2 on a usage error, 1 on a
 * socket error. Built by the tests wherever linux/can.h exists; run it where the kernel has CAN. */
#include <errno.h>
#include <linux/can.h>
#include <linux/can/raw.h>
#include <net/if.h>
#include <poll.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/ioctl.h>
#include <sys/socket.h>
#include <time.h>
#include <unistd.h>

#include "nav_node.h"
#include "nav_params.h" /* generated from the config: tools.firmware.params_header */

static nav_node_t node; /* the program's one node; the runtime itself keeps no globals */

static void defaults(nav_node_params_t *p)
{
    static const float P0[9] = FW_P0;
    unsigned i;
    memset(p, 0, sizeof(*p));
    p->runtime = fw_params;
    for (i = 0; i < 9u; i++) {
        p->P0[i] = P0[i];
    }
    p->max_delta_counter = FW_MAX_DELTA_COUNTER;
    p->feedback_timeout_ticks = FW_FEEDBACK_TIMEOUT_TICKS;
    p->feedback_recover_ticks = FW_FEEDBACK_RECOVER_TICKS;
}

static long long now_us(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (long long)ts.tv_sec * 1000000LL + (long long)ts.tv_nsec / 1000LL;
}

int main(int argc, char **argv)
{
    nav_node_params_t params = {0};
    struct sockaddr_can addr;
    struct ifreq ifr;
    long window_ms = 20;
    long long deadline = -1; /* us: the end of the sync window, -1 while none is open */
    int s;
    if (argc < 2 || argc > 3 || strlen(argv[1]) >= IFNAMSIZ) {
        fprintf(stderr, "usage: %s IFNAME [WINDOW_MS]\n", argv[0]);
        return 2;
    }
    if (argc == 3) {
        window_ms = strtol(argv[2], NULL, 10);
        if (window_ms < 1 || window_ms > 1000) {
            fprintf(stderr, "usage: %s IFNAME [WINDOW_MS in 1..1000]\n", argv[0]);
            return 2;
        }
    }
    defaults(&params);
    if (nav_node_init(&node, &params) != NAV_OK) {
        fprintf(stderr, "nav_node_init failed\n");
        return 1;
    }
    s = socket(PF_CAN, SOCK_RAW, CAN_RAW);
    if (s < 0) {
        fprintf(stderr, "socket(PF_CAN): %s\n", strerror(errno));
        return 1;
    }
    memset(&ifr, 0, sizeof(ifr));
    memcpy(ifr.ifr_name, argv[1], strlen(argv[1]));
    if (ioctl(s, SIOCGIFINDEX, &ifr) < 0) {
        fprintf(stderr, "%s: %s\n", argv[1], strerror(errno));
        return 1;
    }
    memset(&addr, 0, sizeof(addr));
    addr.can_family = AF_CAN;
    addr.can_ifindex = ifr.ifr_ifindex;
    if (bind(s, (struct sockaddr *)&addr, sizeof(addr)) < 0) {
        fprintf(stderr, "bind: %s\n", strerror(errno));
        return 1;
    }
    for (;;) {
        struct pollfd pfd = {s, POLLIN, 0};
        long long wait_us = deadline < 0 ? 1000000LL : deadline - now_us();
        int r = poll(&pfd, 1, wait_us <= 0 ? 0 : (int)((wait_us + 999LL) / 1000LL));
        if (r > 0) {
            struct can_frame cf;
            nav_can_frame_t f;
            if (read(s, &cf, sizeof(cf)) != (ssize_t)sizeof(cf)) {
                continue;
            }
            /* an extended, remote (RTR) or error frame carries none of our data: the node
               counts it as an unknown frame */
            f.id = (cf.can_id & (CAN_EFF_FLAG | CAN_RTR_FLAG | CAN_ERR_FLAG)) != 0u
                       ? 0xFFFFFFFFu
                       : (cf.can_id & CAN_SFF_MASK);
            f.len = cf.can_dlc;
            memcpy(f.data, cf.data, sizeof(f.data));
            (void)nav_node_rx(&node, &f);
            if (f.id == 0x80u) { /* the window closes window_ms after SYNC, to the us */
                deadline = now_us() + 1000LL * window_ms;
            }
        }
        if (deadline >= 0 && now_us() >= deadline) {
            nav_can_frame_t out[NAV_NODE_MAX_TX];
            uint32_t n = 0u, i;
            deadline = -1;
            (void)nav_node_tick(&node, out, &n);
            for (i = 0u; i < n; i++) {
                struct can_frame cf;
                memset(&cf, 0, sizeof(cf));
                cf.can_id = out[i].id;
                cf.can_dlc = out[i].len;
                memcpy(cf.data, out[i].data, out[i].len);
                if (write(s, &cf, sizeof(cf)) != (ssize_t)sizeof(cf)) {
                    fprintf(stderr, "write: %s\n", strerror(errno));
                }
            }
        }
    }
}
