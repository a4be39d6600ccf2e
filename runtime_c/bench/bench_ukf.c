/* Nanoseconds per runtime step in C alone: UKF predict + update with 5 landmarks + entropy +
 * policy lookup, over argv[1] steps (default 200000). Build: see tools/bench.py (it compiles
 * and runs this program). POSIX timer. */
#define _POSIX_C_SOURCE 199309L
#include <stdio.h>
#include <stdlib.h>
#include <time.h>

#include "nav_policy.h"
#include "nav_ukf.h"
#include NAV_POLICY_DATA

int main(int argc, char **argv)
{
    nav_ukf_t ukf;
    nav_policy_t pol;
    nav_ukf_params_t p = {NAV_R(1.0),  NAV_R(2.0),  NAV_R(0.0),  NAV_R(0.01), NAV_R(0.0002),
                          NAV_R(0.0),  NAV_R(0.01), NAV_R(0.02), NAV_R(0.33), NAV_R(0.0), 8u};
    const nav_real_t x0[3] = {NAV_R(1.0), NAV_R(0.0), NAV_R(0.0)};
    const nav_real_t P0[9] = {NAV_R(0.0025), 0, 0, 0, NAV_R(0.0025), 0, 0, 0, NAV_R(0.001225)};
    nav_obs_t obs[5];
    const long steps = argc > 1 ? strtol(argv[1], NULL, 10) : 200000L;
    long i;
    int j;
    nav_real_t h = 0;
    float v = 0.0f, sink = 0.0f;
    struct timespec t0, t1;
    double ns;
    if (steps < 1) {
        fprintf(stderr, "usage: %s [steps >= 1]\n", argv[0]);
        return 2;
    }
    if (nav_ukf_init(&ukf, &p, x0, P0) != NAV_OK || nav_policy_init(&pol, &nav_policy_data) != NAV_OK) {
        return 1;
    }
    clock_gettime(CLOCK_MONOTONIC, &t0);
    for (i = 0; i < steps; ++i) {
        nav_real_t cx = ukf.x[0], cy = ukf.x[1];
        (void)nav_ukf_predict(&ukf, NAV_R(0.01), NAV_R(0.0101));
        for (j = 0; j < 5; ++j) { /* landmarks ahead, measured from the true pose (1 + t, 0, 0) */
            obs[j].lx = cx + NAV_R(0.25) + NAV_R(0.05) * (nav_real_t)j;
            obs[j].ly = cy + NAV_R(0.04) * (nav_real_t)(j - 2);
            obs[j].range = nav_hypot(obs[j].lx - cx, obs[j].ly - cy);
            obs[j].bearing = nav_atan2(obs[j].ly - cy, obs[j].lx - cx);
        }
        (void)nav_ukf_update(&ukf, obs, 5u);
        (void)nav_ukf_entropy(&ukf, &h);
        (void)nav_policy_lookup(&pol, NAV_R(5.0), NAV_R(0.0), (float)h, 1u, &v);
        sink += v;
    }
    clock_gettime(CLOCK_MONOTONIC, &t1);
    ns = ((double)(t1.tv_sec - t0.tv_sec) * 1e9 + (double)(t1.tv_nsec - t0.tv_nsec)) / (double)steps;
    printf("%.1f %g\n", ns, (double)sink);
    return 0;
}
