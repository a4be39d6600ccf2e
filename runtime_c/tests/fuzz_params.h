/* The node parameters the fuzz harnesses run with: the shipped filter and controller values
 * (configs/blurnav.toml), the fixture policy's decision period, the default E2E and feedback
 * tolerances; and their random stream. */
#ifndef FUZZ_PARAMS_H
#define FUZZ_PARAMS_H

#include <string.h>

#include "nav_node.h"
#include NAV_POLICY_DATA /* the build names the policy header (the fixture's) */

/* xorshift64: the harnesses' one random stream, seeded by the caller */
static uint64_t rng_state;
static uint32_t next32(void)
{
    rng_state ^= rng_state << 13;
    rng_state ^= rng_state >> 7;
    rng_state ^= rng_state << 17;
    return (uint32_t)(rng_state >> 16);
}

static void fuzz_node_params(nav_node_params_t *p)
{
    memset(p, 0, sizeof(*p));
    p->runtime.ukf.alpha = 1.0f;
    p->runtime.ukf.beta = 2.0f;
    p->runtime.ukf.wheel_noise_rel = 0.01f;
    p->runtime.ukf.wheel_noise_abs = 0.0002f;
    p->runtime.ukf.yaw_noise_per_m = 0.1f;
    p->runtime.ukf.range_std = 0.01f;
    p->runtime.ukf.bearing_std = 0.02f;
    p->runtime.ukf.wheel_base = 0.33f;
    p->runtime.ukf.gate_chi2 = 13.82f;
    p->runtime.ukf.max_observations = 8u;
    p->runtime.controller.k_heading = 2.0f;
    p->runtime.controller.max_turn_rate = 1.5f;
    p->runtime.controller.hold_radius = 0.05f;
    p->runtime.controller.wheel_base = 0.33f;
    p->runtime.controller.camera_offset = 0.35f;
    p->runtime.controller.max_wheel_speed = 1.2f;
    p->runtime.controller.lookahead = 1.0f;
    p->runtime.waypoint_reach = 0.3f;
    p->runtime.decision_ticks = 5u;
    p->runtime.policy = &nav_policy_data;
    p->P0[0] = p->P0[4] = 0.0025f;
    p->P0[8] = 0.0012f;
    p->max_delta_counter = 3u;
    p->feedback_timeout_ticks = 3u;
    p->feedback_recover_ticks = 2u;
}

#endif /* FUZZ_PARAMS_H */
