/* The bxCAN driver: see nav_bxcan.h. Register bits from RM0090's bxCAN register descriptions. */
#include "nav_bxcan.h"

#define MCR_INRQ (1u << 0)
#define MCR_SLEEP (1u << 1)
#define MCR_TXFP (1u << 2)
#define MCR_ABOM (1u << 6)
#define MSR_INAK (1u << 0)
#define MSR_SLAK (1u << 1)
#define TSR_RQCP(m) (1u << (8u * (m)))
#define TSR_TXOK(m) (1u << (8u * (m) + 1u))
#define TSR_TME(m) (1u << (26u + (m)))
#define RF0R_FMP 3u
#define RF0R_FOVR (1u << 4)
#define RF0R_RFOM (1u << 5)
#define ESR_EPVF (1u << 1)
#define ESR_BOFF (1u << 2)
#define TIR_TXRQ (1u << 0)
#define RIR_RTR (1u << 1)
#define RIR_IDE (1u << 2)
#define FMR_FINIT (1u << 0)
#define STD_ID_MAX 0x7FFu

/* wait until (MSR & mask) == want, at most NAV_BXCAN_MAX_POLLS reads */
static nav_status_t wait_msr(nav_bxcan_regs_t *r, uint32_t mask, uint32_t want)
{
    uint32_t i;
    for (i = 0u; i < NAV_BXCAN_MAX_POLLS; ++i) {
        if ((NAV_BXCAN_READ(r->MSR) & mask) == want) {
            return NAV_OK;
        }
    }
    return NAV_E_TIMEOUT;
}

/* 16-bit list filters: bank b holds ids 4b .. 4b+3 (the last id repeated in unused slots), each
   as STID << 5 with RTR = IDE = 0, so only standard data frames can match */
static void set_filters(nav_bxcan_regs_t *r, const uint16_t *ids, uint32_t n)
{
    uint32_t banks = (n + 3u) / 4u, mask = (1u << banks) - 1u, b, j;
    NAV_BXCAN_WRITE(r->FMR, NAV_BXCAN_READ(r->FMR) | FMR_FINIT);
    NAV_BXCAN_WRITE(r->FA1R, NAV_BXCAN_READ(r->FA1R) & ~mask);
    NAV_BXCAN_WRITE(r->FM1R, NAV_BXCAN_READ(r->FM1R) | mask);   /* list mode */
    NAV_BXCAN_WRITE(r->FS1R, NAV_BXCAN_READ(r->FS1R) & ~mask);  /* dual 16-bit scale */
    NAV_BXCAN_WRITE(r->FFA1R, NAV_BXCAN_READ(r->FFA1R) & ~mask); /* FIFO 0 */
    for (b = 0u; b < banks; ++b) {
        uint32_t v[4];
        for (j = 0u; j < 4u; ++j) {
            uint32_t k = 4u * b + j;
            v[j] = (uint32_t)ids[k < n ? k : n - 1u] << 5;
        }
        NAV_BXCAN_WRITE(r->filter[b].FR1, v[0] | (v[1] << 16));
        NAV_BXCAN_WRITE(r->filter[b].FR2, v[2] | (v[3] << 16));
    }
    NAV_BXCAN_WRITE(r->FA1R, NAV_BXCAN_READ(r->FA1R) | mask);
    NAV_BXCAN_WRITE(r->FMR, NAV_BXCAN_READ(r->FMR) & ~FMR_FINIT);
}

nav_status_t nav_bxcan_init(nav_bxcan_t *self, nav_bxcan_regs_t *regs,
                            const nav_bxcan_timing_t *timing, const uint16_t *ids, uint32_t n)
{
    const nav_bxcan_timing_t *t = timing;
    nav_status_t st;
    uint32_t i;
    if (self == NULL || regs == NULL || t == NULL || ids == NULL || n < 1u ||
        n > NAV_BXCAN_MAX_IDS || t->brp < 1u || t->brp > 1024u || t->ts1 < 1u ||
        t->ts1 > 16u || t->ts2 < 1u || t->ts2 > 8u || t->sjw < 1u || t->sjw > 4u) {
        return NAV_E_ARG;
    }
    for (i = 0u; i < n; ++i) {
        if (ids[i] > STD_ID_MAX) {
            return NAV_E_ARG;
        }
    }
    self->regs = regs;
    self->ready = 0u;
    self->tx_frames = self->tx_busy = self->tx_failed = 0u;
    self->rx_frames = self->rx_overruns = self->error_passive = self->bus_off = 0u;
    self->last_esr = 0u;
    /* sleep -> initialization: SLAK clear and INAK set */
    NAV_BXCAN_WRITE(regs->MCR, (NAV_BXCAN_READ(regs->MCR) & ~MCR_SLEEP) | MCR_INRQ);
    st = wait_msr(regs, MSR_INAK | MSR_SLAK, MSR_INAK);
    if (st != NAV_OK) {
        return st;
    }
    /* automatic bus-off recovery; transmit in request order; overwrite-free FIFO is the reset */
    NAV_BXCAN_WRITE(regs->MCR, NAV_BXCAN_READ(regs->MCR) | MCR_ABOM | MCR_TXFP);
    NAV_BXCAN_WRITE(regs->BTR, ((t->sjw - 1u) << 24) | ((t->ts2 - 1u) << 20) |
                                   ((t->ts1 - 1u) << 16) | (t->brp - 1u));
    set_filters(regs, ids, n);
    /* initialization -> normal: INAK clears after 11 recessive bits */
    NAV_BXCAN_WRITE(regs->MCR, NAV_BXCAN_READ(regs->MCR) & ~MCR_INRQ);
    st = wait_msr(regs, MSR_INAK, 0u);
    if (st != NAV_OK) {
        return st;
    }
    self->ready = 1u;
    return NAV_OK;
}

nav_status_t nav_bxcan_send(nav_bxcan_t *self, const nav_can_frame_t *frame)
{
    nav_bxcan_regs_t *r;
    uint32_t tsr, m;
    const uint8_t *d;
    if (self == NULL || frame == NULL || frame->len > 8u || frame->id > STD_ID_MAX) {
        return NAV_E_ARG;
    }
    if (self->ready != 1u) {
        return NAV_E_NOT_READY;
    }
    r = self->regs;
    tsr = NAV_BXCAN_READ(r->TSR);
    for (m = 0u; m < 3u && (tsr & TSR_TME(m)) == 0u; ++m) {
    }
    if (m == 3u) {
        self->tx_busy++;
        return NAV_E_BUSY;
    }
    d = frame->data;
    NAV_BXCAN_WRITE(r->tx[m].TDTR, frame->len);
    NAV_BXCAN_WRITE(r->tx[m].TDLR, (uint32_t)d[0] | ((uint32_t)d[1] << 8) |
                                       ((uint32_t)d[2] << 16) | ((uint32_t)d[3] << 24));
    NAV_BXCAN_WRITE(r->tx[m].TDHR, (uint32_t)d[4] | ((uint32_t)d[5] << 8) |
                                       ((uint32_t)d[6] << 16) | ((uint32_t)d[7] << 24));
    NAV_BXCAN_WRITE(r->tx[m].TIR, (frame->id << 21) | TIR_TXRQ); /* the request goes last */
    self->tx_frames++;
    return NAV_OK;
}

uint32_t nav_bxcan_receive(nav_bxcan_t *self, nav_can_frame_t *frame)
{
    nav_bxcan_regs_t *r;
    uint32_t rf, rir, lo, hi, i;
    if (self == NULL || frame == NULL || self->ready != 1u) {
        return 0u;
    }
    r = self->regs;
    rf = NAV_BXCAN_READ(r->RF0R);
    if ((rf & RF0R_FOVR) != 0u) {
        self->rx_overruns++;
        NAV_BXCAN_WRITE(r->RF0R, RF0R_FOVR); /* rc_w1 */
    }
    if ((rf & RF0R_FMP) == 0u) {
        return 0u;
    }
    rir = NAV_BXCAN_READ(r->rx[0].RIR);
    /* the filters pass standard data frames only; anything else is an unknown frame */
    frame->id = (rir & (RIR_IDE | RIR_RTR)) != 0u ? 0xFFFFFFFFu : rir >> 21;
    frame->len = (uint8_t)(NAV_BXCAN_READ(r->rx[0].RDTR) & 0xFu);
    lo = NAV_BXCAN_READ(r->rx[0].RDLR);
    hi = NAV_BXCAN_READ(r->rx[0].RDHR);
    for (i = 0u; i < 4u; ++i) {
        frame->data[i] = (uint8_t)(lo >> (8u * i));
        frame->data[4u + i] = (uint8_t)(hi >> (8u * i));
    }
    NAV_BXCAN_WRITE(r->RF0R, RF0R_RFOM); /* release the output mailbox */
    self->rx_frames++;
    return 1u;
}

uint32_t nav_bxcan_errors(nav_bxcan_t *self)
{
    nav_bxcan_regs_t *r;
    uint32_t esr, tsr, m;
    if (self == NULL || self->ready != 1u) {
        return 0u;
    }
    r = self->regs;
    esr = NAV_BXCAN_READ(r->ESR);
    if ((esr & ESR_EPVF) != 0u && (self->last_esr & ESR_EPVF) == 0u) {
        self->error_passive++;
    }
    if ((esr & ESR_BOFF) != 0u && (self->last_esr & ESR_BOFF) == 0u) {
        self->bus_off++;
    }
    self->last_esr = esr;
    tsr = NAV_BXCAN_READ(r->TSR);
    for (m = 0u; m < 3u; ++m) {
        if ((tsr & TSR_RQCP(m)) != 0u) {
            if ((tsr & TSR_TXOK(m)) == 0u) {
                self->tx_failed++;
            }
            NAV_BXCAN_WRITE(r->TSR, TSR_RQCP(m)); /* rc_w1: clears RQCP, TXOK, ALST, TERR */
        }
    }
    return esr;
}
