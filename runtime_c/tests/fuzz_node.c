/* Random and mutational fuzzing of the controller node's frame decoders (nav_node_rx over the
 * generated CAN codec and nav_e2e), for a build with ASan and UBSan:
 *
 *   fuzz_node N SEED [cia402]  ->  prints "inputs N accepted A refused R ticks T", exit 0
 *
 * Inputs: random IDs (a known one 3 times in 4) with random lengths 0..15 and bytes; valid
 * E2E-protected feedback with random payloads; mutations (bit flips) of valid frames; a mission
 * now and then so the node also runs. Every 16 inputs the sync window ends (nav_node_tick);
 * its commands must stay finite and within the DBC range. With `cia402` the node has the CiA 402
 * motor profile (drives 3 and 4): the drives' frames (TPDOs, EMCY, heartbeat) join the inputs,
 * and every RPDO's target velocity must stay within 2 m/s at the rim. Exit 1 on a violated
 * invariant. */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fuzz_params.h"
#include "nav_node.h"


static const uint32_t ids[] = {0x80u, 0x101u, 0x102u, 0x181u, 0x182u, 0x201u,
                               0x202u, 0x301u, 0x302u, 0x401u, 0x402u};
static const uint32_t drive_ids[] = {0x083u, 0x084u, 0x183u, 0x184u, 0x283u,
                                     0x284u, 0x583u, 0x584u, 0x703u, 0x704u};
/* commissioning: the heartbeat and RPDO1's COB-ID (node id added) */
static const nav_cia402_sdo_t sdo[] = {
    {.index = 0x1017u, .subindex = 0u, .size = 2u, .value = 100u},
    {.index = 0x1400u, .subindex = 1u, .size = 4u | NAV_CIA402_SDO_PLUS_NODE_ID, .value = 0x200u},
};
#define COUNTS_PER_M 182531.6f

/* The tick's frames: their number, and with CiA 402 every RPDO's target within 2 m/s. */
static int check_tick(const nav_can_frame_t *out, uint32_t n_out, int cia402)
{
    uint32_t k;
    if (n_out < 4u || n_out > NAV_NODE_MAX_TX || (!cia402 && n_out != 4u)) {
        return 0;
    }
    for (k = 0; k < n_out && cia402; k++) {
        if ((out[k].id & 0x780u) == 0x200u) {
            int32_t v = (int32_t)((uint32_t)out[k].data[2] | ((uint32_t)out[k].data[3] << 8) |
                                  ((uint32_t)out[k].data[4] << 16) | ((uint32_t)out[k].data[5] << 24));
            if (out[k].len != 7u || out[k].data[6] != 3u || fabs((double)v) > 2.0 * (double)COUNTS_PER_M) {
                return 0;
            }
        }
    }
    return 1;
}

static nav_node_t node;

static int fc_heartbeat(uint32_t id)
{
    return (id & 0x780u) == 0x700u;
}

int main(int argc, char **argv)
{
    nav_node_params_t p;
    nav_e2e_tx_t tx[2];
    unsigned long n, i, accepted = 0, refused = 0, ticks = 0;
    int cia402;
    if (argc != 3 && !(argc == 4 && strcmp(argv[3], "cia402") == 0)) {
        fprintf(stderr, "usage: %s N SEED [cia402]\n", argv[0]);
        return 2;
    }
    cia402 = argc == 4;
    n = strtoul(argv[1], NULL, 10);
    rng_state = 0x9E3779B97F4A7C15ull ^ strtoull(argv[2], NULL, 10);
    fuzz_node_params(&p);
    if (cia402) {
        p.motor_profile = NAV_MOTOR_CIA402;
        p.cia402.node_id[0] = 3u;
        p.cia402.node_id[1] = 4u;
        p.cia402.controller_id = 1u;
        p.cia402.counts_per_m = COUNTS_PER_M;
        p.cia402.polarity[0] = 1;
        p.cia402.polarity[1] = -1;
        p.cia402.drive_timeout_ticks = 3u;
        p.cia402.enable_timeout_ticks = 20u;
        p.cia402.sdo = sdo;
        p.cia402.n_sdo = 2u;
        p.cia402.sdo_timeout_ticks = 3u;
        p.cia402.following_tolerance = 1000;
        p.cia402.following_ticks = 3u;
    }
    if (nav_node_init(&node, &p) != NAV_OK) {
        return 1;
    }
    (void)nav_e2e_tx_init(&tx[0]);
    (void)nav_e2e_tx_init(&tx[1]);
    for (i = 0; i < n; i++) {
        nav_can_frame_t f;
        uint32_t r = next32(), k;
        memset(&f, 0, sizeof(f));
        for (k = 0; k < 8u; k++) {
            f.data[k] = (uint8_t)next32();
        }
        switch (r & 3u) {
        case 0u: /* anything */
            f.id = (r & 0x30u) ? ids[(r >> 8) % (sizeof(ids) / sizeof(ids[0]))] : (next32() & 0x7FFu);
            f.len = (uint8_t)(next32() % 16u);
            if (cia402 && (r & 0x40u)) { /* a drive's frame, often of its right length */
                f.id = drive_ids[(r >> 8) % (sizeof(drive_ids) / sizeof(drive_ids[0]))];
                if (r & 0x80u) {
                    uint32_t fc = f.id & 0x780u;
                    f.len = fc == 0x080u || fc == 0x580u ? 8u : fc == 0x180u ? 6u
                            : fc == 0x280u ? 5u : 1u;
                }
                if ((f.id & 0x780u) == 0x580u && (r & 0x400u)) { /* answers an entry */
                    const nav_cia402_sdo_t *e = &sdo[(r >> 11) & 1u];
                    f.data[0] = (r & 0x3000u) == 0x3000u ? 0x80u : 0x60u; /* abort or confirmed */
                    f.data[1] = (uint8_t)(e->index & 0xFFu);
                    f.data[2] = (uint8_t)(e->index >> 8);
                    f.data[3] = e->subindex;
                }
                if (fc_heartbeat(f.id) && (r & 0x100u)) {
                    f.data[0] = (r & 0x200u) ? 0x05u : 0x7Fu; /* operational / pre-operational */
                }
                if ((f.id & 0x780u) == 0x180u && (r & 0x400u)) {
                    f.data[0] = 0x37u; /* operation enabled */
                    f.data[1] = 0x02u;
                }
            }
            break;
        case 1u: { /* valid feedback, random payload, sometimes one bit flipped */
            uint32_t w = (r >> 4) & 1u;
            f.id = w ? 0x182u : 0x181u;
            f.len = 8u;
            if (r & 0x100u) { /* often an answer to the last SYNC, which the node uses */
                f.data[6] = (uint8_t)(node.sync_tick & 0xFFu);
                f.data[7] = (uint8_t)(node.sync_tick >> 8);
            }
            (void)nav_e2e_protect(&tx[w], (uint16_t)(f.id ^ ((r & 0x200u) ? node.epoch : 0u)),
                                  f.data);
            if ((r & 0xC0u) == 0u) {
                f.data[(r >> 8) & 7u] ^= (uint8_t)(1u << ((r >> 12) & 7u));
            }
            break;
        }
        case 2u: /* mission and camera frames of the right length */
            f.id = ids[5u + ((r >> 8) % 4u)];
            f.len = 8u;
            break;
        default: /* SYNC */
            f.id = 0x80u;
            f.len = (uint8_t)((r & 0x100u) ? 4u : (next32() % 9u));
            break;
        }
        if (nav_node_rx(&node, &f) == NAV_OK) {
            accepted++;
        } else {
            refused++;
        }
        if ((i & 15u) == 15u) {
            nav_can_frame_t out[NAV_NODE_MAX_TX];
            uint32_t n_out = 0u;
            if (nav_node_tick(&node, out, &n_out) != NAV_OK || !check_tick(out, n_out, cia402)) {
                fprintf(stderr, "tick failed at input %lu\n", i);
                return 1;
            }
            if (!isfinite(node.cmd.v_left) || !isfinite(node.cmd.v_right) ||
                fabs((double)node.cmd.v_left) > 2.0 || fabs((double)node.cmd.v_right) > 2.0) {
                fprintf(stderr, "bad command at input %lu\n", i);
                return 1;
            }
            ticks++;
        }
    }
    printf("inputs %lu accepted %lu refused %lu ticks %lu mode %u runtime_refused %u\n", n, accepted,
           refused, ticks, (unsigned)node.mode, (unsigned)node.counters.runtime_refused);
    return 0;
}
