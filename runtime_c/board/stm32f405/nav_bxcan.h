/// The STM32F4 bxCAN peripheral (RM0090, "Controller area network (bxCAN)") as the node's link:
/// initialization with a bounded handshake, 16-bit identifier-list filters for the frames the
/// node takes, the three transmit mailboxes, receive FIFO 0, and the error states, counted.
///
/// Every register access goes through NAV_BXCAN_READ / NAV_BXCAN_WRITE: volatile accesses on the
/// target, a register-level model's hooks in the host tests (runtime_c/tests/bxcan_model.c), so
/// the same driver code runs on both.
#ifndef NAV_BXCAN_H
#define NAV_BXCAN_H

#include <stddef.h>
#include <stdint.h>

#include "nav_node.h"
#include "nav_status.h"

/// The register block (RM0090 bxCAN register map; offsets checked at compile time below).
typedef struct nav_bxcan_regs {
    volatile uint32_t MCR, MSR, TSR, RF0R, RF1R, IER, ESR, BTR; ///< 0x000 .. 0x01C
    uint32_t reserved0[88];
    struct {
        volatile uint32_t TIR, TDTR, TDLR, TDHR;
    } tx[3]; ///< 0x180: transmit mailboxes
    struct {
        volatile uint32_t RIR, RDTR, RDLR, RDHR;
    } rx[2]; ///< 0x1B0: receive FIFO output mailboxes
    uint32_t reserved1[12];
    volatile uint32_t FMR, FM1R; ///< 0x200, 0x204
    uint32_t reserved2;
    volatile uint32_t FS1R; ///< 0x20C
    uint32_t reserved3;
    volatile uint32_t FFA1R; ///< 0x214
    uint32_t reserved4;
    volatile uint32_t FA1R; ///< 0x21C
    uint32_t reserved5[8];
    struct {
        volatile uint32_t FR1, FR2;
    } filter[28]; ///< 0x240: filter banks
} nav_bxcan_regs_t;

typedef char nav_bxcan_check_tx[(offsetof(nav_bxcan_regs_t, tx) == 0x180u) ? 1 : -1];
typedef char nav_bxcan_check_rx[(offsetof(nav_bxcan_regs_t, rx) == 0x1B0u) ? 1 : -1];
typedef char nav_bxcan_check_fmr[(offsetof(nav_bxcan_regs_t, FMR) == 0x200u) ? 1 : -1];
typedef char nav_bxcan_check_fa1r[(offsetof(nav_bxcan_regs_t, FA1R) == 0x21Cu) ? 1 : -1];
typedef char nav_bxcan_check_bank[(offsetof(nav_bxcan_regs_t, filter) == 0x240u) ? 1 : -1];

#ifndef NAV_BXCAN_READ
#define NAV_BXCAN_READ(reg) (reg)
#define NAV_BXCAN_WRITE(reg, value) ((reg) = (value))
#endif

#ifndef NAV_BXCAN_MAX_POLLS
#define NAV_BXCAN_MAX_POLLS 100000u ///< reads of MSR before a handshake counts as timed out
#endif
#if NAV_BXCAN_MAX_POLLS < 1u
#error "NAV_BXCAN_MAX_POLLS must be at least 1"
#endif
#define NAV_BXCAN_MAX_IDS 28u /* 16-bit list mode: 4 identifiers per bank, 7 banks */

/// Bit timing: bit rate = f_APB1 / (brp (1 + ts1 + ts2)); sample point (1 + ts1) / (1 + ts1 + ts2).
typedef struct nav_bxcan_timing {
    uint32_t brp; ///< prescaler, 1..1024
    uint32_t ts1; ///< time segment 1 in quanta, 1..16
    uint32_t ts2; ///< time segment 2 in quanta, 1..8
    uint32_t sjw; ///< resynchronization jump width in quanta, 1..4
} nav_bxcan_timing_t;

/// Caller-owned driver state: the registers and the counters of what went wrong.
typedef struct nav_bxcan {
    nav_bxcan_regs_t *regs;
    uint32_t ready;          ///< 1 after a successful nav_bxcan_init
    uint32_t tx_frames;      ///< frames handed to a mailbox
    uint32_t tx_busy;        ///< sends refused: every mailbox pending (fault counter)
    uint32_t tx_failed;      ///< mailboxes that ended in a transmit error (fault counter)
    uint32_t rx_frames;      ///< frames taken from FIFO 0
    uint32_t rx_overruns;    ///< FIFO 0 overruns: a frame lost (fault counter)
    uint32_t error_passive;  ///< entries into error passive (fault counter)
    uint32_t bus_off;        ///< entries into bus-off (fault counter)
    uint32_t last_esr;       ///< ESR at the last nav_bxcan_errors
} nav_bxcan_t;

/// Leave sleep, enter initialization (waits for MSR.INAK, at most NAV_BXCAN_MAX_POLLS reads),
/// set automatic bus-off recovery and FIFO transmit order, program the bit timing, accept
/// exactly the n standard data-frame identifiers ids[] into FIFO 0 (16-bit list filters; remote
/// and extended frames never match), and leave initialization (waits for INAK to clear, which
/// needs 11 recessive bits on the bus). NAV_E_ARG: a NULL pointer, n = 0 or > NAV_BXCAN_MAX_IDS,
/// an identifier above 0x7FF or a timing out of range; NAV_E_TIMEOUT: a handshake did not
/// complete (no transceiver, a bus held dominant). Cost: O(n) plus the handshakes.
nav_status_t nav_bxcan_init(nav_bxcan_t *self, nav_bxcan_regs_t *regs,
                            const nav_bxcan_timing_t *timing, const uint16_t *ids, uint32_t n);

/// Queue one frame in a free transmit mailbox. NAV_E_BUSY (counted) when all three are pending;
/// NAV_E_ARG for a NULL pointer, a length above 8 or an identifier above 0x7FF;
/// NAV_E_NOT_READY before a successful init. Cost: O(1).
nav_status_t nav_bxcan_send(nav_bxcan_t *self, const nav_can_frame_t *frame);

/// Take the oldest frame of FIFO 0 into *frame and release it: returns 1, or 0 when the FIFO is
/// empty (or on a NULL pointer, or before init). Counts an overrun the FIFO flagged. Cost: O(1).
uint32_t nav_bxcan_receive(nav_bxcan_t *self, nav_can_frame_t *frame);

/// Read the error state: counts each entry into error passive and bus-off, and each mailbox
/// that ended in a transmit error (clearing its flags). Returns the ESR read (TEC in bits
/// 23:16, REC in 31:24, BOFF bit 2, EPVF bit 1). Cost: O(1).
uint32_t nav_bxcan_errors(nav_bxcan_t *self);

#endif /* NAV_BXCAN_H */
