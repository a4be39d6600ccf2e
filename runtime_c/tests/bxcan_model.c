/* The bxCAN register model (bxcan_model.h), and the driver compiled against it: every register
   access of nav_bxcan.c goes through the model's hooks. */
#define NAV_BXCAN_READ(reg) bxcan_model_read(&(reg))
#define NAV_BXCAN_WRITE(reg, value) bxcan_model_write(&(reg), (value))
#define NAV_BXCAN_MAX_POLLS 1000u

#include "bxcan_model.h"

#include <string.h>

nav_bxcan_regs_t bxcan_model_regs;

static struct {
    uint32_t handshake_reads, bus_idle, countdown, hold_tx;
    uint32_t order[3], pending; /* mailboxes in request order */
    bxcan_model_frame_t fifo[3];
    uint32_t level;
} m;

#define R (&bxcan_model_regs)
#define OFF(reg) ((uint32_t)((const volatile uint8_t *)(reg) - (const volatile uint8_t *)R))

void bxcan_model_reset(void)
{
    memset(R, 0, sizeof(*R));
    memset(&m, 0, sizeof(m));
    R->MCR = 0x00010002u;  /* DBF, SLEEP */
    R->MSR = 0x00000C02u;  /* SLAK, RX and SAMP high */
    R->TSR = 0x1C000000u;  /* three empty mailboxes */
    R->BTR = 0x01230000u;
    R->FMR = 0x2A1C0E01u;  /* FINIT, CAN2SB = 14 */
    R->FA1R = 0u;
    m.handshake_reads = 2u;
    m.bus_idle = 1u;
}

void bxcan_model_set_handshake(uint32_t reads, uint32_t bus_idle)
{
    m.handshake_reads = reads;
    m.bus_idle = bus_idle;
}

void bxcan_model_set_hold_tx(uint32_t hold) { m.hold_tx = hold; }

uint32_t bxcan_model_fifo_level(void) { return m.level; }

/* MSR follows MCR after handshake_reads reads: INAK = INRQ (leaving init needs an idle bus),
   SLAK = SLEEP and not INRQ */
static void settle_msr(void)
{
    uint32_t want_inak = R->MCR & 1u, want_slak = ((R->MCR >> 1) & 1u) && !want_inak;
    uint32_t inak = R->MSR & 1u, slak = (R->MSR >> 1) & 1u;
    if (inak == want_inak && slak == want_slak) {
        m.countdown = m.handshake_reads;
        return;
    }
    if (inak && !want_inak && !m.bus_idle) {
        return; /* 11 recessive bits never come */
    }
    if (m.countdown > 0u) {
        m.countdown--;
        return;
    }
    R->MSR = (R->MSR & ~3u) | want_inak | (want_slak << 1);
    m.countdown = m.handshake_reads;
}

static void send_now(uint32_t mb, uint32_t ok);

static uint32_t fifo_rir(const bxcan_model_frame_t *f)
{
    return (f->ide ? (f->id << 3) | 4u : f->id << 21) | (f->rtr ? 2u : 0u);
}

static void load_output_mailbox(void)
{
    const bxcan_model_frame_t *f = &m.fifo[0];
    uint32_t i, lo = 0u, hi = 0u;
    if (m.level == 0u) {
        memset((void *)&R->rx[0], 0, sizeof(R->rx[0]));
        return;
    }
    for (i = 0u; i < 4u; ++i) {
        lo |= (uint32_t)f->data[i] << (8u * i);
        hi |= (uint32_t)f->data[4u + i] << (8u * i);
    }
    R->rx[0].RIR = fifo_rir(f);
    R->rx[0].RDTR = f->len & 0xFu;
    R->rx[0].RDLR = lo;
    R->rx[0].RDHR = hi;
}

uint32_t bxcan_model_read(volatile uint32_t *reg)
{
    uint32_t off = OFF(reg);
    if (off == 0x004u) {
        settle_msr();
    } else if (off == 0x00Cu) {
        R->RF0R = (R->RF0R & ~3u) | m.level;
    }
    return *reg;
}

void bxcan_model_write(volatile uint32_t *reg, uint32_t value)
{
    uint32_t off = OFF(reg), init = R->MSR & 1u, b;
    if (off == 0x000u) {
        R->MCR = value;
    } else if (off == 0x008u) { /* TSR: rc_w1 per mailbox */
        for (b = 0u; b < 3u; ++b) {
            if (value & (1u << (8u * b))) {
                R->TSR &= ~(0x8Fu << (8u * b));
            }
        }
    } else if (off == 0x00Cu) { /* RF0R: RFOM releases, FULL and FOVR rc_w1 */
        R->RF0R &= ~(value & 0x18u);
        if ((value & 0x20u) && m.level > 0u) {
            memmove(&m.fifo[0], &m.fifo[1], sizeof(m.fifo[0]) * 2u);
            m.level--;
            R->RF0R &= ~0x08u;
            load_output_mailbox();
        }
    } else if (off == 0x01Cu) {
        if (init) { /* BTR: writable in initialization mode only */
            R->BTR = value;
        }
    } else if (off >= 0x180u && off < 0x1B0u) { /* a transmit mailbox */
        uint32_t mb = (off - 0x180u) / 16u;
        if ((R->TSR & (1u << (26u + mb))) == 0u) {
            return; /* pending: writes are ignored */
        }
        *reg = value;
        if ((off - 0x180u) % 16u == 0u && (value & 1u)) { /* TIR.TXRQ */
            R->TSR &= ~(1u << (26u + mb));
            m.order[m.pending++] = mb;
            if (!m.hold_tx) {
                send_now(mb, 1u);
            }
        }
    } else if (off == 0x200u) {
        R->FMR = value;
    } else if (off == 0x21Cu) {
        R->FA1R = value;
    } else if (off >= 0x204u && off < 0x240u) { /* FM1R, FS1R, FFA1R: only with FINIT */
        if (R->FMR & 1u) {
            *reg = value;
        }
    } else if (off >= 0x240u && off < 0x240u + 28u * 8u) { /* a bank: inactive or FINIT */
        b = (off - 0x240u) / 8u;
        if ((R->FMR & 1u) || !(R->FA1R & (1u << b))) {
            *reg = value;
        }
    } else {
        *reg = value;
    }
}

static bxcan_model_frame_t sent[64];
static uint32_t n_sent;

static void send_now(uint32_t mb, uint32_t ok)
{
    bxcan_model_frame_t *f;
    uint32_t tir = R->tx[mb].TIR, i;
    if (n_sent < 64u) {
        f = &sent[n_sent++];
        f->ide = (tir >> 2) & 1u;
        f->rtr = (tir >> 1) & 1u;
        f->id = f->ide ? tir >> 3 : tir >> 21;
        f->len = R->tx[mb].TDTR & 0xFu;
        for (i = 0u; i < 4u; ++i) {
            f->data[i] = (uint8_t)(R->tx[mb].TDLR >> (8u * i));
            f->data[4u + i] = (uint8_t)(R->tx[mb].TDHR >> (8u * i));
        }
    }
    R->tx[mb].TIR &= ~1u;
    R->TSR |= (1u << (26u + mb)) | (1u << (8u * mb)) | (ok ? (2u << (8u * mb)) : (8u << (8u * mb)));
    for (i = 0u; i + 1u < m.pending; ++i) {
        m.order[i] = m.order[i + 1u];
    }
    m.pending--;
}

uint32_t bxcan_model_transmit(bxcan_model_frame_t *out, uint32_t ok)
{
    if (m.pending > 0u) {
        send_now(m.order[0], ok);
    } else if (n_sent == 0u) {
        return 0u;
    }
    if (n_sent == 0u) {
        return 0u;
    }
    *out = sent[0];
    memmove(&sent[0], &sent[1], sizeof(sent[0]) * (n_sent - 1u));
    n_sent--;
    return 1u;
}

/* the 16- or 32-bit image of a frame's identifier, as a filter compares it (RM0090 filter
   bank scale and mode configuration) */
static uint32_t image32(const bxcan_model_frame_t *f)
{
    return fifo_rir(f) & ~1u;
}

static uint32_t image16(const bxcan_model_frame_t *f)
{
    uint32_t exid_hi = f->ide ? (f->id >> 15) & 7u : 0u;
    uint32_t stid = f->ide ? f->id >> 18 : f->id;
    return (stid << 5) | (f->rtr ? 0x10u : 0u) | (f->ide ? 8u : 0u) | exid_hi;
}

uint32_t bxcan_model_deliver(const bxcan_model_frame_t *f)
{
    uint32_t b, hit = 0u;
    if ((R->MSR & 1u) || (R->FMR & 1u)) {
        return 0u; /* in initialization: not on the bus; FINIT: filters inactive */
    }
    for (b = 0u; b < 14u && !hit; ++b) {
        uint32_t r1 = R->filter[b].FR1, r2 = R->filter[b].FR2;
        uint32_t list = (R->FM1R >> b) & 1u, wide = (R->FS1R >> b) & 1u;
        if (!((R->FA1R >> b) & 1u) || ((R->FFA1R >> b) & 1u)) {
            continue; /* inactive, or assigned to FIFO 1 (not modelled) */
        }
        if (wide) {
            uint32_t x = image32(f);
            hit = list ? (x == (r1 & ~1u) || x == (r2 & ~1u)) : ((x ^ r1) & r2 & ~1u) == 0u;
        } else {
            uint32_t x = image16(f), ids[4] = {r1 & 0xFFFFu, r1 >> 16, r2 & 0xFFFFu, r2 >> 16};
            hit = list ? (x == ids[0] || x == ids[1] || x == ids[2] || x == ids[3])
                       : (((x ^ ids[0]) & ids[1]) == 0u || ((x ^ ids[2]) & ids[3]) == 0u);
        }
    }
    if (!hit) {
        return 0u;
    }
    if (m.level == 3u) { /* RFLM = 0: the last message is overwritten */
        m.fifo[2] = *f;
        R->RF0R |= 0x10u;
    } else {
        m.fifo[m.level++] = *f;
        if (m.level == 3u) {
            R->RF0R |= 0x08u;
        }
    }
    load_output_mailbox();
    return 1u;
}

void bxcan_model_set_error_counters(uint32_t tec, uint32_t rec)
{
    uint32_t esr = R->ESR & 0x70u; /* keep LEC */
    if (tec > 255u) {
        tec = 255u;
        esr |= 4u; /* bus-off */
    }
    esr |= (tec > 127u || rec > 127u) ? 2u : 0u;
    esr |= (tec >= 96u || rec >= 96u) ? 1u : 0u;
    R->ESR = esr | (tec << 16) | ((rec & 0xFFu) << 24);
}

/* the driver itself, its registers behind the model (the hooks are defined above) */
#include "nav_bxcan.c"
