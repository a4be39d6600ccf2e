/* The controller node on a Linux SocketCAN interface: nav_node over a raw CAN socket.
 *
 *   nav_socketcan IFNAME [WINDOW_MS [LOG]]
 *
 * Frames from the bus go to nav_node_rx. The sync window a SYNC opens ends as soon as the node
 * has everything it takes each tick (nav_node_window_complete: both wheels' fresh feedback and
 * the camera's frame end), at the latest WINDOW_MS (default 20) after the SYNC; then
 * nav_node_tick's frames are written back. A frame belongs to the window by the kernel's
 * receive time stamp (SO_TIMESTAMPNS), not by when this program got round to reading it: the
 * window holds every frame stamped within WINDOW_MS of its SYNC's stamp, so a program scheduled
 * late still ticks on the frames that came in time, and a frame stamped later goes to the next
 * window. With LOG, every frame the program takes and sends is written to that file in
 * candump's log format (`(stamp) IFNAME ID#DATA`, a received frame with its kernel stamp, a
 * sent one with the time it was written), in the order the node saw them: replayed into a
 * node, the log gives the same frames again. The parameters come from nav_params.h, generated
 * from configs/blurnav.toml by `blurnav header --params`. Exit 2 on a usage error, 1 on a
 * socket or log file error. Built by the tests wherever linux/can.h exists; run it where the
 * kernel has CAN. */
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
#include <sys/uio.h>
#include <time.h>
#include <unistd.h>

#include "nav_node.h"
#include "nav_params.h" /* generated from the config: blurnav header --params */

static nav_node_t node; /* the program's one node; the runtime itself keeps no globals */
static FILE *log_file;  /* the LOG argument's file, NULL without one */
static const char *ifname;

#define SETTLE_NS 1000000LL
/* after its deadline the window stays open this long (1 ms) for the frames stamped before the
   deadline to reach the socket's queue: stamping and queueing are two steps in the kernel */

static long long now_ns(void) /* the clock of the kernel's receive stamps */
{
    struct timespec ts;
    clock_gettime(CLOCK_REALTIME, &ts);
    return (long long)ts.tv_sec * 1000000000LL + (long long)ts.tv_nsec;
}

/* One frame from the socket and its receive stamp (ns); 0 on success. */
static int read_frame(int s, struct can_frame *cf, long long *stamp_ns)
{
    union {
        char buf[CMSG_SPACE(sizeof(struct timespec))];
        struct cmsghdr align;
    } ctl;
    struct iovec iov = {cf, sizeof(*cf)};
    struct msghdr msg;
    struct cmsghdr *c;
    memset(&msg, 0, sizeof(msg));
    msg.msg_iov = &iov;
    msg.msg_iovlen = 1;
    msg.msg_control = ctl.buf;
    msg.msg_controllen = sizeof(ctl.buf);
    if (recvmsg(s, &msg, 0) != (ssize_t)sizeof(*cf)) {
        return -1;
    }
    *stamp_ns = now_ns(); /* a frame without a stamp (none requested or truncated): now */
    for (c = CMSG_FIRSTHDR(&msg); c != NULL; c = CMSG_NXTHDR(&msg, c)) {
        if (c->cmsg_level == SOL_SOCKET && c->cmsg_type == SCM_TIMESTAMPNS) {
            struct timespec ts;
            memcpy(&ts, CMSG_DATA(c), sizeof(ts));
            *stamp_ns = (long long)ts.tv_sec * 1000000000LL + (long long)ts.tv_nsec;
        }
    }
    return 0;
}

/* One frame into the log, candump's format: (seconds.microseconds) IFNAME ID#DATA. */
static void log_frame(long long stamp_ns, uint32_t id, const uint8_t *data, uint32_t len)
{
    uint32_t i;
    if (log_file == NULL) {
        return;
    }
    fprintf(log_file, "(%lld.%06lld) %s %03X#", stamp_ns / 1000000000LL,
            (stamp_ns % 1000000000LL) / 1000LL, ifname, (unsigned)id);
    for (i = 0u; i < len; i++) {
        fprintf(log_file, "%02X", (unsigned)data[i]);
    }
    fputc('\n', log_file);
}

/* The window ends: the node's tick, its frames written to the bus (and the log). */
static void close_window(int s)
{
    nav_can_frame_t out[NAV_NODE_MAX_TX];
    uint32_t n = 0u, i;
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
        log_frame(now_ns(), out[i].id, out[i].data, out[i].len);
    }
    if (log_file != NULL) {
        (void)fflush(log_file); /* a program stopped by a signal loses at most one window */
    }
}

int main(int argc, char **argv)
{
    nav_node_params_t params = {0};
    struct sockaddr_can addr;
    struct ifreq ifr;
    long window_ms = 20;
    long long deadline = -1; /* ns stamp: the end of the sync window, -1 while none is open */
    int s, on = 1;
    if (argc < 2 || argc > 4 || strlen(argv[1]) >= IFNAMSIZ) {
        fprintf(stderr, "usage: %s IFNAME [WINDOW_MS [LOG]]\n", argv[0]);
        return 2;
    }
    ifname = argv[1];
    if (argc >= 3) {
        window_ms = strtol(argv[2], NULL, 10);
        if (window_ms < 1 || window_ms > 1000) {
            fprintf(stderr, "usage: %s IFNAME [WINDOW_MS in 1..1000]\n", argv[0]);
            return 2;
        }
    }
    if (argc == 4 && (log_file = fopen(argv[3], "w")) == NULL) {
        fprintf(stderr, "%s: %s\n", argv[3], strerror(errno));
        return 1;
    }
    nav_node_params_default(&params);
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
    if (setsockopt(s, SOL_SOCKET, SO_TIMESTAMPNS, &on, sizeof(on)) < 0) {
        fprintf(stderr, "SO_TIMESTAMPNS: %s\n", strerror(errno));
        return 1;
    }
    for (;;) {
        struct pollfd pfd = {s, POLLIN, 0};
        long long wait_ns = deadline < 0 ? 1000000000LL : deadline + SETTLE_NS - now_ns();
        int r = poll(&pfd, 1, wait_ns <= 0 ? 0 : (int)((wait_ns + 999999LL) / 1000000LL));
        if (r > 0) {
            struct can_frame cf;
            nav_can_frame_t f;
            long long stamp;
            if (read_frame(s, &cf, &stamp) != 0) {
                continue;
            }
            if (deadline >= 0 && stamp > deadline) { /* stamped after the window: the next one */
                deadline = -1;
                close_window(s);
            }
            /* an extended, remote (RTR) or error frame carries none of our data: the node
               counts it as an unknown frame */
            f.id = (cf.can_id & (CAN_EFF_FLAG | CAN_RTR_FLAG | CAN_ERR_FLAG)) != 0u
                       ? 0xFFFFFFFFu
                       : (cf.can_id & CAN_SFF_MASK);
            f.len = cf.can_dlc;
            memcpy(f.data, cf.data, sizeof(f.data));
            log_frame(stamp, cf.can_id & CAN_EFF_MASK, cf.data, cf.can_dlc);
            (void)nav_node_rx(&node, &f);
            if (f.id == 0x80u) { /* the window closes window_ms after SYNC's stamp */
                deadline = stamp + 1000000LL * window_ms;
            }
            if (deadline >= 0 && nav_node_window_complete(&node)) { /* all of this tick's in */
                deadline = -1;
                close_window(s);
            }
            continue; /* every queued frame is read before the clock is looked at */
        }
        if (deadline >= 0 && now_ns() >= deadline + SETTLE_NS) {
            deadline = -1;
            close_window(s);
        }
    }
}
