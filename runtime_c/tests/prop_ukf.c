/* Property test: random predict/update steps, bad inputs mixed in; after every step x and P are
 * finite and P is symmetric positive definite. Usage: prop_ukf STEPS SEED. Exit 0 when all hold.
 * Prints: steps, violations, and the fault counters. */
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>

#include "nav_ukf.h"

static uint64_t rng_state;

static uint64_t next_u64(void) /* xorshift64* */
{
    rng_state ^= rng_state >> 12;
    rng_state ^= rng_state << 25;
    rng_state ^= rng_state >> 27;
    return rng_state * 2685821657736338717ull;
}

static double uniform(double lo, double hi)
{
    return lo + (hi - lo) * (double)(next_u64() >> 11) * (1.0 / 9007199254740992.0);
}

static nav_real_t bad_or(double good)
{
    const double u = uniform(0.0, 1.0);
    if (u < 0.002) {
        return (nav_real_t)NAN;
    }
    if (u < 0.004) {
        return (nav_real_t)INFINITY;
    }
    if (u < 0.006) {
        return (nav_real_t)1e30;
    }
    return (nav_real_t)good;
}

static int healthy(const nav_ukf_t *u)
{
    nav_real_t a, b, c, d11, d22, det2, det3;
    int i;
    for (i = 0; i < 3; ++i) {
        if (!isfinite(u->x[i])) {
            return 0;
        }
    }
    for (i = 0; i < 9; ++i) {
        if (!isfinite(u->P[i])) {
            return 0;
        }
    }
    if (u->P[1] != u->P[3] || u->P[2] != u->P[6] || u->P[5] != u->P[7]) {
        return 0;
    }
    /* positive definite: leading principal minors > 0 (Sylvester) */
    a = u->P[0];
    b = u->P[1];
    c = u->P[2];
    d11 = u->P[4];
    d22 = u->P[8];
    det2 = a * d11 - b * b;
    det3 = a * (d11 * d22 - u->P[5] * u->P[5]) - b * (b * d22 - u->P[5] * c) +
           c * (b * u->P[5] - d11 * c);
    return a > 0 && det2 > 0 && det3 > 0;
}

int main(int argc, char **argv)
{
    const long steps = argc > 1 ? atol(argv[1]) : 1000000L;
    nav_ukf_params_t p = {NAV_R(1.0),  NAV_R(2.0),  NAV_R(0.0),  NAV_R(0.01), NAV_R(0.0002),
                          NAV_R(0.01), NAV_R(0.01), NAV_R(0.02), NAV_R(0.33), NAV_R(13.82), 8u,
                          10u,         NAV_R(0.05), NAV_R(0.05)};
    const nav_real_t x0[3] = {NAV_R(1.0), NAV_R(0.0), NAV_R(0.0)};
    const nav_real_t P0[9] = {NAV_R(0.0025), 0, 0, 0, NAV_R(0.0025), 0, 0, 0, NAV_R(0.001225)};
    nav_ukf_t u;
    nav_obs_t obs[12];
    long s, violations = 0;
    long counts[NAV_STATUS_COUNT] = {0};
    rng_state = argc > 2 ? (uint64_t)atoll(argv[2]) * 0x9E3779B97F4A7C15ull + 1u : 1u;
    if (nav_ukf_init(&u, &p, x0, P0) != NAV_OK) {
        return 2;
    }
    for (s = 0; s < steps; ++s) {
        nav_status_t st;
        uint32_t n, j;
        const double ds = uniform(-0.05, 0.12), dth = uniform(-0.05, 0.05);
        st = nav_ukf_predict(&u, bad_or(ds - 0.165 * dth), bad_or(ds + 0.165 * dth));
        counts[st]++;
        n = (uint32_t)(next_u64() % 13u); /* up to 12: more than NAV_MAX_OBS */
        for (j = 0; j < n; ++j) {
            /* a landmark 0.2..0.5 m ahead of the true-ish pose; sometimes far off */
            const double r = uniform(0.2, 0.5), b = uniform(-0.6, 0.6);
            const double off = uniform(0.0, 1.0) < 0.05 ? uniform(-10.0, 10.0) : 0.0;
            const double th = (double)u.x[2];
            obs[j].lx = bad_or((double)u.x[0] + r * cos(th + b) + off);
            obs[j].ly = bad_or((double)u.x[1] + r * sin(th + b));
            obs[j].range = bad_or(r + uniform(-0.02, 0.02));
            obs[j].bearing = bad_or(b + uniform(-0.04, 0.04));
        }
        st = nav_ukf_update(&u, obs, n);
        counts[st]++;
        if (!healthy(&u)) {
            violations++;
        }
        if (s % 5000 == 4999) { /* keep the pose bounded: the robot is re-placed, as in a new run */
            if (nav_ukf_init(&u, &p, x0, P0) != NAV_OK) {
                return 2;
            }
        }
    }
    printf("steps=%ld violations=%ld ok=%ld nonfinite=%ld range=%ld numeric=%ld\n", steps,
           violations, counts[NAV_OK], counts[NAV_E_NONFINITE], counts[NAV_E_RANGE],
           counts[NAV_E_NUMERIC]);
    return violations == 0 ? 0 : 1;
}
