#include "nav_cia402.h"

#if NAV_CIA402

#include <stddef.h>
#include <string.h>

/* Controlwords (CiA 402, table 28) */
#define CW_DISABLE_VOLTAGE 0x0000u
#define CW_SHUTDOWN 0x0006u
#define CW_SWITCH_ON 0x0007u
#define CW_ENABLE_OPERATION 0x000Fu
#define CW_FAULT_RESET 0x0080u

/* NMT (CiA 301) */
#define NMT_START 0x01u
#define NMT_RESET_COMMUNICATION 0x82u
#define NMT_OPERATIONAL 0x05u
#define NMT_NONE 0xFFu

#define TPDO1_LEN 6u
#define TPDO2_LEN 5u
#define RPDO1_LEN 7u
#define MODE_PROFILE_VELOCITY 3u /* 0x6060 */
#define EMCY_LEN 8u
#define SDO_LEN 8u

/* SDO command specifiers (CiA 301, expedited transfer) */
#define SDO_DOWNLOAD_EXPEDITED 0x23u /* ccs 1, e = 1, s = 1; | (4 - size) << 2 */
#define SDO_DOWNLOAD_RESPONSE 0x60u
#define SDO_ABORT 0x80u
#define SDO_ABORT_GENERAL 0x08000000u /* an abort that gave code 0 */

static uint16_t rd16(const uint8_t *b)
{
    return (uint16_t)((uint16_t)b[0] | (uint16_t)((uint16_t)b[1] << 8));
}

static int32_t rd32(const uint8_t *b)
{
    uint32_t u = (uint32_t)b[0] | ((uint32_t)b[1] << 8) | ((uint32_t)b[2] << 16) |
                 ((uint32_t)b[3] << 24);
    return (int32_t)u; /* two's complement, as INTEGER32 is on the wire */
}

static void wr32(uint8_t *b, int32_t v)
{
    uint32_t u = (uint32_t)v;
    b[0] = (uint8_t)(u & 0xFFu);
    b[1] = (uint8_t)((u >> 8) & 0xFFu);
    b[2] = (uint8_t)((u >> 16) & 0xFFu);
    b[3] = (uint8_t)(u >> 24);
}

static int valid_id(uint8_t id)
{
    return id >= 1u && id <= 127u;
}

/* 1 when an sdo[] entry has size 1, 2 or 4 and a value that fits it with any node id added. */
static int valid_sdo(const nav_cia402_sdo_t *e)
{
    uint32_t size = (uint32_t)e->size & ~NAV_CIA402_SDO_PLUS_NODE_ID;
    uint32_t max = size == 1u ? 0xFFu : size == 2u ? 0xFFFFu : 0xFFFFFFFFu;
    uint32_t add = (e->size & NAV_CIA402_SDO_PLUS_NODE_ID) != 0u ? 127u : 0u;
    return (size == 1u || size == 2u || size == 4u) && e->value <= max - add;
}

nav_status_t nav_cia402_init(nav_cia402_t *self, const nav_cia402_params_t *params)
{
    uint32_t i;
    if (self == NULL || params == NULL || !valid_id(params->node_id[0]) ||
        !valid_id(params->node_id[1]) || !valid_id(params->controller_id) ||
        params->node_id[0] == params->node_id[1] ||
        params->controller_id == params->node_id[0] ||
        params->controller_id == params->node_id[1] || !isfinite(params->counts_per_m) ||
        !(params->counts_per_m > NAV_R(0.0)) || params->drive_timeout_ticks < 1u ||
        params->enable_timeout_ticks < 1u || params->n_sdo > 255u ||
        (params->n_sdo > 0u && params->sdo == NULL) || params->sdo_timeout_ticks < 1u ||
        params->following_tolerance < 0 || params->following_ticks < 1u) {
        return NAV_E_ARG;
    }
    for (i = 0u; i < 2u; i++) {
        if (params->polarity[i] != 1 && params->polarity[i] != -1) {
            return NAV_E_ARG;
        }
    }
    for (i = 0u; i < params->n_sdo; i++) {
        if (!valid_sdo(&params->sdo[i])) {
            return NAV_E_ARG;
        }
    }
    (void)memset(self, 0, sizeof(*self));
    self->p = *params;
    for (i = 0u; i < 2u; i++) {
        self->drive[i].nmt = NMT_NONE;
    }
    self->ready = 1u;
    return NAV_OK;
}

/* The drive (0, 1) whose frame `id` is, and the function code (id & 0x780); -1 if none. */
static int drive_of(const nav_cia402_t *self, uint32_t id, uint32_t *function)
{
    uint32_t i;
    if (id > 0x7FFu) {
        return -1;
    }
    for (i = 0u; i < 2u; i++) {
        if ((id & 0x7Fu) == (uint32_t)self->p.node_id[i]) {
            uint32_t fc = id & 0x780u;
            if (fc == 0x180u || fc == 0x280u || fc == 0x080u || fc == 0x580u || fc == 0x700u) {
                *function = fc;
                return (int)i;
            }
        }
    }
    return -1;
}

int nav_cia402_owns(const nav_cia402_t *self, uint32_t id)
{
    uint32_t fc = 0u;
    return self != NULL && self->ready == 1u && drive_of(self, id, &fc) >= 0;
}

nav_cia402_state_t nav_cia402_state_of(uint16_t sw)
{
    if ((sw & 0x4Fu) == 0x00u) {
        return NAV_CIA402_NOT_READY;
    }
    if ((sw & 0x4Fu) == 0x40u) {
        return NAV_CIA402_SWITCH_ON_DISABLED;
    }
    if ((sw & 0x6Fu) == 0x21u) {
        return NAV_CIA402_READY;
    }
    if ((sw & 0x6Fu) == 0x23u) {
        return NAV_CIA402_SWITCHED_ON;
    }
    if ((sw & 0x6Fu) == 0x27u) {
        return NAV_CIA402_OPERATION_ENABLED;
    }
    if ((sw & 0x6Fu) == 0x07u) {
        return NAV_CIA402_QUICK_STOP;
    }
    if ((sw & 0x4Fu) == 0x0Fu) {
        return NAV_CIA402_FAULT_REACTION;
    }
    if ((sw & 0x4Fu) == 0x08u) {
        return NAV_CIA402_FAULT;
    }
    return NAV_CIA402_UNKNOWN;
}

static nav_status_t wrong_length(nav_cia402_t *self)
{
    self->counters.wrong_length++;
    return NAV_E_RANGE;
}

/* A TPDO1 of drive d after an RPDO1 that commanded it enabled: its velocity actual further
   than following_tolerance from that command counts; following_ticks in a row are a following
   error (the drive is then no longer enabled, in this sync window already). Switch on disabled
   clears it. */
static void watch_following(nav_cia402_t *self, nav_cia402_drive_t *d)
{
    nav_cia402_state_t state = nav_cia402_state_of(d->statusword);
    int64_t e = (int64_t)d->velocity - (int64_t)d->commanded;
    if (state == NAV_CIA402_SWITCH_ON_DISABLED) {
        d->not_following = 0u; /* stepped down: it may come up again */
    }
    if (d->follow == 0u || state != NAV_CIA402_OPERATION_ENABLED) {
        d->off_ticks = 0u;
    } else if ((e < 0 ? -e : e) <= (int64_t)self->p.following_tolerance) {
        d->off_ticks = 0u;
    } else if (++d->off_ticks >= self->p.following_ticks) {
        d->off_ticks = 0u;
        d->not_following = 1u;
        self->counters.following_errors++;
    }
    d->follow = 0u; /* one answer per command */
}

static void rx_status(nav_cia402_t *self, nav_cia402_drive_t *d, const uint8_t *data)
{
    uint16_t sw = rd16(data);
    int was_fault = d->have_status != 0u && nav_cia402_state_of(d->statusword) == NAV_CIA402_FAULT;
    if (nav_cia402_state_of(sw) == NAV_CIA402_FAULT && !was_fault) {
        self->counters.faults++;
    }
    d->statusword = sw;
    d->velocity = rd32(&data[2]);
    d->have_status = 1u;
    watch_following(self, d);
}

static int commissioned(const nav_cia402_t *self, const nav_cia402_drive_t *d)
{
    return d->sdo_next >= self->p.n_sdo;
}

/* The drive's answer to the outstanding request: confirmed (the next entry) or aborted
   (commissioning stops). Anything else, or an answer with nothing asked, changes nothing. */
static void rx_sdo(nav_cia402_t *self, nav_cia402_drive_t *d, const uint8_t *data)
{
    const nav_cia402_sdo_t *e;
    if (d->sdo_wait == 0u || commissioned(self, d)) {
        return;
    }
    e = &self->p.sdo[d->sdo_next];
    if (rd16(&data[1]) != e->index || data[3] != e->subindex) {
        return;
    }
    if (data[0] == SDO_DOWNLOAD_RESPONSE) {
        d->sdo_next++;
        d->sdo_wait = 0u;
        d->waiting_ticks = 0u; /* progress: commissioning takes its time, not the enable's */
        self->counters.sdo_writes++;
    } else if (data[0] == SDO_ABORT) {
        uint32_t code = (uint32_t)rd32(&data[4]);
        d->sdo_abort = code != 0u ? code : SDO_ABORT_GENERAL;
        d->sdo_wait = 0u;
        self->counters.sdo_aborts++;
    }
}

/* The drive's settings are its stored ones again (a boot-up), or may be (a reset sent):
   commissioning starts again from the first entry. */
static void forget_settings(nav_cia402_drive_t *d)
{
    d->sdo_next = 0u;
    d->sdo_wait = 0u;
    d->sdo_abort = 0u;
    d->not_following = 0u;
}

static void rx_heartbeat(nav_cia402_drive_t *d, uint8_t state)
{
    if (state == 0x00u) { /* boot-up: its settings are the stored ones again */
        forget_settings(d);
        d->reset_due = 0u; /* a reset asked for, the boot-up it would bring has come */
    }
    if (state != NMT_OPERATIONAL) {
        d->have_status = 0u; /* its statusword is stale until its TPDOs resume */
    }
    d->nmt = state;
    d->hb_age = 0u;
    d->hb_lost = 0u;
}

nav_status_t nav_cia402_rx(nav_cia402_t *self, const nav_can_frame_t *frame)
{
    uint32_t fc = 0u;
    int i;
    nav_cia402_drive_t *d;
    if (self == NULL || frame == NULL) {
        return NAV_E_ARG;
    }
    if (self->ready != 1u) {
        return NAV_E_NOT_READY;
    }
    i = drive_of(self, frame->id, &fc);
    if (i < 0) {
        return NAV_E_RANGE;
    }
    d = &self->drive[i];
    switch (fc) {
    case 0x180u:
        if (frame->len != TPDO1_LEN) {
            return wrong_length(self);
        }
        rx_status(self, d, frame->data);
        return NAV_OK;
    case 0x280u:
        if (frame->len != TPDO2_LEN) {
            return wrong_length(self);
        }
        d->position = rd32(frame->data);
        d->fresh_position = 1u;
        return NAV_OK;
    case 0x080u:
        if (frame->len != EMCY_LEN) {
            return wrong_length(self);
        }
        d->emcy_code = rd16(frame->data);
        if (d->emcy_code != 0u) {
            d->emcy_pending = 1u;
            self->counters.emcy++;
        }
        return NAV_OK;
    case 0x580u:
        if (frame->len != SDO_LEN) {
            return wrong_length(self);
        }
        rx_sdo(self, d, frame->data);
        return NAV_OK;
    default: /* 0x700: heartbeat or boot-up */
        if (frame->len != 1u) {
            return wrong_length(self);
        }
        rx_heartbeat(d, frame->data[0]);
        return NAV_OK;
    }
}

int nav_cia402_enabled(const nav_cia402_t *self, uint32_t wheel)
{
    const nav_cia402_drive_t *d;
    if (self == NULL || self->ready != 1u || wheel > 1u) {
        return 0;
    }
    d = &self->drive[wheel];
    return commissioned(self, d) && d->nmt == NMT_OPERATIONAL && d->have_status != 0u &&
           d->emcy_pending == 0u && d->not_following == 0u &&
           nav_cia402_state_of(d->statusword) == NAV_CIA402_OPERATION_ENABLED;
}

int nav_cia402_stuck(const nav_cia402_t *self, uint32_t wheel)
{
    if (self == NULL || self->ready != 1u || wheel > 1u) {
        return 0;
    }
    return self->drive[wheel].stuck != 0u || self->drive[wheel].not_following != 0u;
}

/* Count a tick of drive d asked to drive (run) and not enabled; stuck at the limit. */
static void watch_enable(nav_cia402_t *self, nav_cia402_drive_t *d, int run, int enabled)
{
    if (!run || enabled) {
        d->waiting_ticks = 0u;
        d->stuck = enabled ? 0u : d->stuck;
        return;
    }
    if (d->waiting_ticks < self->p.enable_timeout_ticks) {
        d->waiting_ticks++;
        if (d->waiting_ticks == self->p.enable_timeout_ticks) {
            d->stuck = 1u;
            self->counters.enable_timeouts++;
        }
    }
}

int nav_cia402_take_position(nav_cia402_t *self, uint32_t wheel, int32_t *position)
{
    nav_cia402_drive_t *d;
    if (self == NULL || position == NULL || self->ready != 1u || wheel > 1u ||
        self->drive[wheel].fresh_position == 0u) {
        return 0;
    }
    d = &self->drive[wheel];
    d->fresh_position = 0u;
    /* mirrored: negate modulo 2^32, as the counter wraps */
    *position = self->p.polarity[wheel] < 0 ? (int32_t)(0u - (uint32_t)d->position) : d->position;
    return 1;
}

/* The controlword of the next step from the drive's state towards operation enabled (run) or
   switch on disabled (not run); a fault is reset on a rising edge of bit 7. */
static uint16_t next_controlword(nav_cia402_t *self, const nav_cia402_drive_t *d, int run)
{
    if (d->have_status == 0u || d->not_following != 0u) {
        return CW_DISABLE_VOLTAGE;
    }
    switch (nav_cia402_state_of(d->statusword)) {
    case NAV_CIA402_FAULT:
        if ((d->controlword & CW_FAULT_RESET) != 0u) {
            return CW_DISABLE_VOLTAGE; /* bit 7 low again: the next reset is an edge */
        }
        self->counters.fault_resets++;
        return CW_FAULT_RESET;
    case NAV_CIA402_SWITCH_ON_DISABLED:
        return run ? CW_SHUTDOWN : CW_DISABLE_VOLTAGE;
    case NAV_CIA402_READY:
        return run ? CW_SWITCH_ON : CW_DISABLE_VOLTAGE;
    case NAV_CIA402_SWITCHED_ON:
    case NAV_CIA402_OPERATION_ENABLED:
        return run ? CW_ENABLE_OPERATION : CW_DISABLE_VOLTAGE;
    default: /* not ready, quick stop, fault reaction, unknown */
        return CW_DISABLE_VOLTAGE;
    }
}

static int32_t to_counts(const nav_cia402_t *self, uint32_t wheel, nav_real_t speed)
{
    nav_real_t v = speed * self->p.counts_per_m * (nav_real_t)self->p.polarity[wheel];
    if (!(nav_fabs(v) < NAV_R(2.0e9))) { /* also NaN */
        return 0;
    }
    return (int32_t)(v + (v >= NAV_R(0.0) ? NAV_R(0.5) : NAV_R(-0.5)));
}

/* A frame in out: id, len, zeroed data. */
static nav_can_frame_t *frame_at(nav_can_frame_t *out, uint32_t id, uint8_t len)
{
    out->id = id;
    out->len = len;
    (void)memset(out->data, 0, sizeof(out->data));
    return out;
}

/* Drive i's next commissioning request into *out; 1 if one is due (none outstanding, or the
   last timed out), else 0. */
static int sdo_request(nav_cia402_t *self, uint32_t i, nav_can_frame_t *out)
{
    nav_cia402_drive_t *d = &self->drive[i];
    const nav_cia402_sdo_t *e;
    uint32_t size, value, k;
    if (commissioned(self, d) || d->sdo_abort != 0u) {
        return 0;
    }
    if (d->sdo_wait >= self->p.sdo_timeout_ticks) {
        self->counters.sdo_timeouts++;
        d->sdo_wait = 0u;
    }
    d->sdo_wait++;
    if (d->sdo_wait != 1u) {
        return 0;
    }
    e = &self->p.sdo[d->sdo_next];
    size = (uint32_t)e->size & ~NAV_CIA402_SDO_PLUS_NODE_ID;
    value = e->value +
            ((e->size & NAV_CIA402_SDO_PLUS_NODE_ID) != 0u ? (uint32_t)self->p.node_id[i] : 0u);
    (void)frame_at(out, 0x600u + (uint32_t)self->p.node_id[i], SDO_LEN);
    out->data[0] = (uint8_t)(SDO_DOWNLOAD_EXPEDITED | ((4u - size) << 2));
    out->data[1] = (uint8_t)(e->index & 0xFFu);
    out->data[2] = (uint8_t)(e->index >> 8);
    out->data[3] = e->subindex;
    for (k = 0u; k < size; k++) {
        out->data[4u + k] = (uint8_t)((value >> (8u * k)) & 0xFFu);
    }
    return 1;
}

/* A commissioned drive whose heartbeat stops may have rebooted with its boot-up lost, and then
   runs its stored settings: the master resets its communication (it answers with a boot-up)
   and commissions it again. One lost while commissioning is not reset: it is being set. */
static void age_heartbeat(nav_cia402_t *self, nav_cia402_drive_t *d)
{
    if (d->nmt == NMT_NONE) {
        return;
    }
    d->hb_age++;
    if (d->hb_age > self->p.drive_timeout_ticks) {
        d->nmt = NMT_NONE;
        d->hb_lost = 1u;
        d->have_status = 0u;
        self->counters.heartbeat_lost++;
        if (commissioned(self, d)) {
            forget_settings(d);
            d->reset_due = 1u;
        }
    }
}

nav_status_t nav_cia402_tick(nav_cia402_t *self, const nav_real_t speed[2], int run,
                             nav_can_frame_t out[NAV_CIA402_MAX_TX], uint32_t *n_out)
{
    uint32_t i, n = 0u;
    if (self == NULL || speed == NULL || out == NULL || n_out == NULL) {
        return NAV_E_ARG;
    }
    if (self->ready != 1u) {
        return NAV_E_NOT_READY;
    }
    for (i = 0u; i < 2u; i++) {
        nav_cia402_drive_t *d = &self->drive[i];
        uint8_t nmt = 0u; /* the NMT command for it, if any */
        if (d->reset_due != 0u) {
            nmt = NMT_RESET_COMMUNICATION;
            d->reset_due = 0u;
            self->counters.drive_resets++;
        } else if (sdo_request(self, i, &out[n]) != 0) {
            n++;
        } else if (commissioned(self, d) && d->nmt != NMT_NONE && d->nmt != NMT_OPERATIONAL) {
            nmt = NMT_START;
            self->counters.nmt_starts++;
        }
        if (nmt != 0u) {
            frame_at(&out[n], 0x000u, 2u)->data[0] = nmt;
            out[n].data[1] = self->p.node_id[i];
            n++;
        }
    }
    for (i = 0u; i < 2u; i++) {
        nav_cia402_drive_t *d = &self->drive[i];
        int enabled = nav_cia402_enabled(self, (uint32_t)i);
        int32_t target = run && enabled ? to_counts(self, i, speed[i]) : 0;
        watch_enable(self, d, run, enabled);
        d->controlword = next_controlword(self, d, run);
        d->commanded = target;
        d->follow = (uint32_t)(run && enabled);
        frame_at(&out[n], 0x200u + (uint32_t)self->p.node_id[i], RPDO1_LEN)->data[0] =
            (uint8_t)(d->controlword & 0xFFu);
        out[n].data[1] = (uint8_t)(d->controlword >> 8);
        wr32(&out[n].data[2], target);
        out[n].data[6] = MODE_PROFILE_VELOCITY;
        n++;
        d->emcy_pending = 0u;
        age_heartbeat(self, d);
    }
    frame_at(&out[n], 0x700u + (uint32_t)self->p.controller_id, 1u)->data[0] = NMT_OPERATIONAL;
    n++;
    *n_out = n;
    return NAV_OK;
}

#else
typedef int nav_cia402_left_out; /* ISO C: a translation unit holds at least one declaration */
#endif /* NAV_CIA402 */
