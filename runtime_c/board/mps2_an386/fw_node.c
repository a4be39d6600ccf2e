/* The controller node as firmware: nav_node behind an SLCAN (Lawicel) link on UART0 of the
 * MPS2-AN386 (CMSDK APB UART at 0x40004000), the text protocol python-can's `slcan` interface
 * speaks. QEMU connects the UART to a TCP port; the HIL bridges it to its CAN bus.
 *
 * Lawicel commands: O/L (open), C (close), S/s (bit rate), V/v (versions), N (serial number),
 * F (status), Z/X/W/M/m (accepted, no effect) -> "\r"; tIIILDD.. (standard frame) -> nav_node_rx,
 * "z\r"; anything else -> BELL. The sync window closes at the camera's end-of-frame marker
 * (CAM_FRAME_END: on a robot, a timer after SYNC; here frames arrive as fast as the host sends
 * them, so the marker keeps the run lock-step): nav_node_tick, and its four frames go out as
 * "tIIILDD..\r". A close after frames have flowed ends the run: exit code 0 by semihosting. */
#include <stdint.h>

#include "fw_traces.h"
#include "nav_node.h"

void board_exit(int code);

#define UART0_BASE 0x40004000u
#define UART_DATA (*(volatile uint32_t *)(UART0_BASE + 0x00u))
#define UART_STATE (*(volatile uint32_t *)(UART0_BASE + 0x04u))
#define UART_CTRL (*(volatile uint32_t *)(UART0_BASE + 0x08u))
#define UART_BAUDDIV (*(volatile uint32_t *)(UART0_BASE + 0x10u))

static nav_node_t node;

static void uart_putc(char c)
{
    while ((UART_STATE & 1u) != 0u) { /* TX full */
    }
    UART_DATA = (uint32_t)(uint8_t)c;
}

static void uart_puts(const char *s)
{
    while (*s != '\0') {
        uart_putc(*s++);
    }
}

static int uart_getc(void)
{
    while ((UART_STATE & 2u) == 0u) { /* RX empty */
    }
    return (int)(UART_DATA & 0xFFu);
}

static int hex(char c)
{
    if (c >= '0' && c <= '9') {
        return c - '0';
    }
    if (c >= 'A' && c <= 'F') {
        return c - 'A' + 10;
    }
    if (c >= 'a' && c <= 'f') {
        return c - 'a' + 10;
    }
    return -1;
}

static void send_frame(const nav_can_frame_t *f)
{
    static const char digits[] = "0123456789ABCDEF";
    char line[1 + 3 + 1 + 16 + 2];
    uint32_t i, n = 0u;
    line[n++] = 't';
    line[n++] = digits[(f->id >> 8) & 0xFu];
    line[n++] = digits[(f->id >> 4) & 0xFu];
    line[n++] = digits[f->id & 0xFu];
    line[n++] = digits[f->len & 0xFu];
    for (i = 0u; i < f->len && i < 8u; i++) {
        line[n++] = digits[f->data[i] >> 4];
        line[n++] = digits[f->data[i] & 0xFu];
    }
    line[n++] = '\r';
    line[n] = '\0';
    uart_puts(line);
}

/* a 't' line: 3 hex digits of ID, one digit of length, 2 per byte; 0 when well formed */
static int parse_frame(const char *s, uint32_t n, nav_can_frame_t *f)
{
    uint32_t i;
    int d;
    if (n < 5u) {
        return 1;
    }
    f->id = 0u;
    for (i = 1u; i <= 3u; i++) {
        if ((d = hex(s[i])) < 0) {
            return 1;
        }
        f->id = (f->id << 4) | (uint32_t)d;
    }
    d = s[4] - '0';
    if (d < 0 || d > 8 || n != 5u + 2u * (uint32_t)d) {
        return 1;
    }
    f->len = (uint8_t)d;
    for (i = 0u; i < 8u; i++) {
        f->data[i] = 0u;
    }
    for (i = 0u; i < f->len; i++) {
        int hi = hex(s[5u + 2u * i]), lo = hex(s[6u + 2u * i]);
        if (hi < 0 || lo < 0) {
            return 1;
        }
        f->data[i] = (uint8_t)((hi << 4) | lo);
    }
    return 0;
}

int main(void)
{
    nav_node_params_t params;
    char line[64];
    uint32_t n = 0u, frames = 0u;
    int opened = 0;
    UART_BAUDDIV = 16u;
    UART_CTRL = 3u; /* TX and RX enabled */
    nav_node_params_default(&params);
    if (nav_node_init(&node, &params) != NAV_OK) {
        return 1;
    }
    for (;;) {
        char c = (char)uart_getc();
        if (c != '\r') {
            if (n < sizeof(line) - 1u) {
                line[n++] = c;
            } else {
                n = sizeof(line); /* too long: refused at the terminator */
            }
            continue;
        }
        if (n == 0u || n >= sizeof(line)) {
            uart_putc('\a');
        } else if (line[0] == 't') {
            nav_can_frame_t f;
            if (parse_frame(line, n, &f) != 0) {
                uart_putc('\a');
            } else {
                frames++;
                (void)nav_node_rx(&node, &f);
                uart_puts("z\r");
                if (f.id == 0x202u) {
                    nav_can_frame_t out[NAV_NODE_MAX_TX];
                    uint32_t k, n_out = 0u;
                    (void)nav_node_tick(&node, out, &n_out);
                    for (k = 0u; k < n_out; k++) {
                        send_frame(&out[k]);
                    }
                }
            }
        } else if (line[0] == 'V') {
            uart_puts("V1013\r");
        } else if (line[0] == 'v') {
            uart_puts("v1013\r");
        } else if (line[0] == 'N') {
            uart_puts("NBLUR\r");
        } else if (line[0] == 'F') {
            uart_puts("F00\r");
        } else if (line[0] == 'O' || line[0] == 'L') {
            opened = 1;
            uart_putc('\r');
        } else if (line[0] == 'C') {
            uart_putc('\r');
            if (opened && frames > 0u) {
                board_exit(0);
            }
            opened = 0;
        } else if (line[0] == 'S' || line[0] == 's' || line[0] == 'Z' || line[0] == 'X' ||
                   line[0] == 'W' || line[0] == 'M' || line[0] == 'm') {
            uart_putc('\r');
        } else {
            uart_putc('\a');
        }
        n = 0u;
    }
}
