/* The controller node under plausible traffic with rare corruption, for a build with ASan and
 * UBSan:
 *
 *   fuzz_traffic TICKS SEED  ->  "ticks T steps S fused F goals G corrupted C dropped D", exit 0
 *
 * A robot drives missions in a 20 m x 4 m mapped hall: each tick a SYNC, both wheels' feedback
 * (E2E-protected, travel integrated from the node's own last command, so the loop is closed),
 * a camera frame of 0..8 landmarks ahead of the true pose with sensor noise, then the end of
 * the sync window. A mission (start and 1..8 waypoints) is sent until the node drives; at the
 * destination (the true pose within 0.3 m of it), or after 600 ticks, a new mission starts.
 * One frame in 64 gets one bit flipped, one in 128 is dropped. After every tick the state must hold: the estimate finite, P symmetric
 * and positive definite, the command finite and within 2 m/s. Unlike fuzz_node (random frames,
 * mostly refused at the door), most ticks here run the filter, the policy and the controller.
 * Exit 1 on a violated invariant. */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fuzz_params.h"
#include "nav_node.h"

#define EPOCH 0xA5C3u /* the SYNC master's epoch: in every protected frame's data ID */

static double uniform(double lo, double hi)
{
    return lo + (hi - lo) * (double)next32() / 4294967296.0;
}

static double normal(double sd)
{
    double u = uniform(1e-12, 1.0), v = uniform(0.0, 1.0);
    return sd * sqrt(-2.0 * log(u)) * cos(6.283185307179586 * v);
}

/* little-endian bit field `len` bits at `start`, two's complement for negative values */
static void put(uint8_t *d, unsigned start, unsigned len, long long value)
{
    unsigned k;
    unsigned long long u = (unsigned long long)value;
    for (k = 0; k < len; k++) {
        unsigned bit = start + k;
        if ((u >> k) & 1ull) {
            d[bit / 8u] |= (uint8_t)(1u << (bit % 8u));
        } else {
            d[bit / 8u] &= (uint8_t)~(1u << (bit % 8u));
        }
    }
}

static long long scaled(double v, double scale)
{
    return llround(v / scale);
}

static nav_node_t node;
static unsigned long corrupted, dropped;

static void deliver(nav_can_frame_t *f)
{
    uint32_t r = next32();
    if ((r & 127u) == 0u) {
        dropped++;
        return;
    }
    if (((r >> 7) & 63u) == 0u && f->len > 0u) {
        uint32_t bit = (r >> 13) % (8u * f->len);
        f->data[bit / 8u] ^= (uint8_t)(1u << (bit % 8u));
        corrupted++;
    }
    (void)nav_node_rx(&node, f);
}

static int check_state(unsigned long tick)
{
    const nav_real_t *P = node.rt.ukf.P;
    double a = P[0], b = P[1], c = P[2], d = P[4], e = P[5], f = P[8];
    double scale = fabs(a) + fabs(d) + fabs(f);
    int i;
    for (i = 0; i < 3; i++) {
        if (!isfinite((double)node.rt.ukf.x[i])) {
            fprintf(stderr, "tick %lu: estimate not finite\n", tick);
            return 0;
        }
    }
    if (fabs((double)P[1] - (double)P[3]) > 1e-6 * scale || fabs((double)P[2] - (double)P[6]) > 1e-6 * scale ||
        fabs((double)P[5] - (double)P[7]) > 1e-6 * scale) {
        fprintf(stderr, "tick %lu: P not symmetric\n", tick);
        return 0;
    }
    if (!(a > 0.0) || !(a * d - b * b > 0.0) ||
        !(a * (d * f - e * e) - b * (b * f - e * c) + c * (b * e - d * c) > 0.0)) {
        fprintf(stderr, "tick %lu: P not positive definite\n", tick);
        return 0;
    }
    if (!isfinite((double)node.cmd.v_left) || !isfinite((double)node.cmd.v_right) ||
        fabs((double)node.cmd.v_left) > 2.0 || fabs((double)node.cmd.v_right) > 2.0) {
        fprintf(stderr, "tick %lu: bad command\n", tick);
        return 0;
    }
    return 1;
}

int main(int argc, char **argv)
{
    nav_node_params_t p;
    nav_e2e_tx_t tx[2];
    double x = 0.0, y = 0.0, th = 0.0, pos[2] = {0.0, 0.0}, wp[8][2];
    unsigned long n, t, steps = 0, fused = 0, goals = 0, mission_ticks = 0;
    uint32_t n_wp = 0u, seq = 0u;
    if (argc != 3) {
        fprintf(stderr, "usage: %s TICKS SEED\n", argv[0]);
        return 2;
    }
    n = strtoul(argv[1], NULL, 10);
    rng_state = 0xD1B54A32D192ED03ull ^ strtoull(argv[2], NULL, 10);
    fuzz_node_params(&p);
    for (t = 0; t < n; t++) {
        nav_can_frame_t f;
        uint32_t k, n_obs, n_out = 0u;
        nav_can_frame_t out[NAV_NODE_MAX_TX];
        int arrived = n_wp > 0u && node.mode == NAV_MODE_RUN &&
                      node.rt.goal_index + 1u == n_wp &&
                      hypot(x - wp[n_wp - 1u][0], y - wp[n_wp - 1u][1]) <= 0.3;
        if (n_wp == 0u || mission_ticks >= 600u || arrived) {
            /* a new mission: a fresh node, a start in the hall, 1..8 waypoints */
            goals += (unsigned long)arrived;
            if (nav_node_init(&node, &p) != NAV_OK) {
                return 1;
            }
            (void)nav_e2e_tx_init(&tx[0]);
            (void)nav_e2e_tx_init(&tx[1]);
            x = uniform(1.0, 19.0);
            y = uniform(-1.5, 1.5);
            th = uniform(-3.14, 3.14);
            pos[0] = pos[1] = 0.0;
            n_wp = 1u + next32() % 8u;
            for (k = 0; k < n_wp; k++) {
                wp[k][0] = uniform(1.0, 19.0);
                wp[k][1] = uniform(-1.5, 1.5);
            }
            mission_ticks = 0u;
        }
        mission_ticks++;
        memset(&f, 0, sizeof(f)); /* SYNC */
        f.id = 0x080u;
        f.len = 4u;
        put(f.data, 0u, 16u, (long long)(t & 0xFFFFu));
        put(f.data, 16u, 16u, (long long)EPOCH);
        deliver(&f);
        if (node.mode == NAV_MODE_WAIT_MISSION) {
            memset(&f, 0, sizeof(f));
            f.id = 0x301u;
            f.len = 8u;
            put(f.data, 0u, 24u, scaled(x, 0.001));
            put(f.data, 24u, 24u, scaled(y, 0.001));
            put(f.data, 48u, 16u, scaled(th, 0.0001));
            deliver(&f);
            for (k = 0; k < n_wp; k++) {
                memset(&f, 0, sizeof(f));
                f.id = 0x302u;
                f.len = 8u;
                put(f.data, 0u, 24u, scaled(wp[k][0], 0.001));
                put(f.data, 24u, 24u, scaled(wp[k][1], 0.001));
                put(f.data, 48u, 6u, (long long)k);
                put(f.data, 54u, 1u, k + 1u == n_wp ? 1 : 0);
                put(f.data, 55u, 9u, 64); /* Room: 1 m, in 1/64 m */
                deliver(&f);
            }
        }
        for (k = 0; k < 2u; k++) { /* the wheels' feedback: cumulative rim travel */
            memset(&f, 0, sizeof(f));
            f.id = k == 0u ? 0x181u : 0x182u;
            f.len = 8u;
            put(f.data, 16u, 32u, scaled(pos[k], 1e-5));
            put(f.data, 48u, 16u, (long long)(t & 0xFFFFu));
            (void)nav_e2e_protect(&tx[k], (uint16_t)(f.id ^ EPOCH), f.data);
            deliver(&f);
        }
        n_obs = next32() % 9u; /* the camera: landmarks ahead of the true pose */
        for (k = 0; k < n_obs; k++) {
            double ax = uniform(0.2, 0.55), ay = uniform(-0.17, 0.17);
            double lx = x + ax * cos(th) - ay * sin(th), ly = y + ax * sin(th) + ay * cos(th);
            double r = hypot(lx - x, ly - y) + normal(0.01);
            double b = atan2(ly - y, lx - x) - th + normal(0.02);
            b = atan2(sin(b), cos(b));
            memset(&f, 0, sizeof(f));
            f.id = 0x201u;
            f.len = 8u;
            put(f.data, 0u, 16u, scaled(lx, 0.001));
            put(f.data, 16u, 16u, scaled(ly, 0.001));
            put(f.data, 32u, 12u, scaled(fabs(r), 0.001));
            put(f.data, 44u, 12u, scaled(b, 0.002));
            put(f.data, 56u, 4u, (long long)seq);
            put(f.data, 60u, 4u, (long long)k);
            deliver(&f);
        }
        memset(&f, 0, sizeof(f));
        f.id = 0x202u;
        f.len = 8u;
        put(f.data, 0u, 4u, (long long)seq);
        put(f.data, 4u, 4u, (long long)n_obs);
        put(f.data, 8u, 16u, (long long)(t & 0xFFFFu));
        deliver(&f);
        seq = (seq + 1u) & 15u;
        if (nav_node_tick(&node, out, &n_out) != NAV_OK || n_out != 4u) {
            fprintf(stderr, "tick %lu: nav_node_tick failed\n", t);
            return 1;
        }
        if (node.mode == NAV_MODE_RUN || node.mode == NAV_MODE_FEEDBACK_LOST) {
            if (!check_state(t)) {
                return 1;
            }
            if (node.mode == NAV_MODE_RUN) {
                steps++;
                fused += node.rt.ukf.last_fused;
            }
        }
        { /* the world: the wheels follow the commands, with slip */
            double dl = (double)node.cmd.v_left * 0.1 * (1.0 + normal(0.01));
            double dr = (double)node.cmd.v_right * 0.1 * (1.0 + normal(0.01));
            double dc = 0.5 * (dl + dr), dth = (dr - dl) / 0.33;
            x += dc * cos(th + 0.5 * dth);
            y += dc * sin(th + 0.5 * dth);
            th = atan2(sin(th + dth), cos(th + dth));
            pos[0] += dl;
            pos[1] += dr;
            if (x < 0.2 || x > 19.8 || fabs(y) > 1.9) {
                n_wp = 0u; /* left the hall: the next tick starts a new mission */
            }
        }
    }
    printf("ticks %lu steps %lu fused %lu goals %lu corrupted %lu dropped %lu\n", n, steps, fused,
           goals, corrupted, dropped);
    return 0;
}
