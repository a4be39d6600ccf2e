/// The onboard loop of one tick, as runtime_py.Navigator.step: odometry predict, camera update,
/// waypoint switching, features (d, phi, h and what the policy's flags add: h against the leg's
/// room, the last-leg flag), policy lookup (every decision_ticks ticks, held in between),
/// controller. All memory in the caller-owned nav_runtime_t.
#ifndef NAV_RUNTIME_H
#define NAV_RUNTIME_H

#include <stdint.h>

#include "nav_controller.h"
#include "nav_policy.h"
#include "nav_ukf.h"

#ifdef __cplusplus
extern "C" {
#endif

#ifndef NAV_MAX_WAYPOINTS
#define NAV_MAX_WAYPOINTS 8
#endif
#if NAV_MAX_WAYPOINTS < 1 || NAV_MAX_WAYPOINTS > 64
#error "NAV_MAX_WAYPOINTS must be in 1..64"
#endif

/// Everything the runtime is configured with (configs/blurnav.toml).
typedef struct nav_runtime_params {
    nav_ukf_params_t ukf;
    nav_controller_params_t controller;
    nav_real_t waypoint_reach; ///< m: the next waypoint becomes the goal this close (estimate)
    uint32_t decision_ticks;   ///< ticks per policy decision, >= 1
    const nav_policy_data_t *policy; ///< bound at init; not copied, must outlive the runtime
} nav_runtime_params_t;

/// Caller-owned runtime state.
typedef struct nav_runtime {
    nav_ukf_t ukf;
    nav_policy_t policy;
    nav_runtime_params_t p;
    nav_real_t waypoints[NAV_MAX_WAYPOINTS][2]; ///< world frame, m; the last is the destination
    nav_real_t h_shift[NAV_MAX_WAYPOINTS]; ///< ln(room / 1 m) of the leg to each waypoint, or 0
    nav_real_t start[2];   ///< x0's position: where the first leg begins (controller.lookahead)
    uint32_t n_waypoints;
    uint32_t goal_index;
    uint32_t ticks;
    nav_real_t d, phi, h;  ///< features of the last tick (eqs. 7-9)
    nav_real_t h_feature;  ///< h as the policy reads it: h - h_shift[goal_index]
    uint32_t last;         ///< 1 while the current waypoint is the destination
    float v_target;        ///< m/s, held between decisions
    uint32_t ready;
} nav_runtime_t;

/// Initialize: bind params->policy (checked by nav_policy_init), the filter, the waypoints
/// (1..NAV_MAX_WAYPOINTS, finite) and `rooms`, the room beside the leg to each waypoint (m,
/// finite, > 0; one per waypoint): required by a policy with NAV_POLICY_F_ROOM, ignored (may be
/// NULL) otherwise. Returns NAV_E_ARG (NULL rooms for a room policy included), NAV_E_NONFINITE, NAV_E_RANGE (a room <= 0) or
/// the first failing status of nav_policy_init / nav_ukf_init; a refused init leaves *self
/// byte-identical. Cost: the policy's CRC, one log per room and one Cholesky factorization of P0.
/// Pre: params->policy outlives the runtime. Changes: *self on NAV_OK only.
nav_status_t nav_runtime_init(nav_runtime_t *self, const nav_runtime_params_t *params,
                              const nav_real_t (*waypoints)[2], const nav_real_t *rooms,
                              uint32_t n_waypoints, const nav_real_t x0[3],
                              const nav_real_t P0[9]);

/// One tick: wheel travel (m) and n camera observations in, wheel command out. A refused
/// sensor input (NaN, out of range: nav_ukf_check_inputs) is returned as its status with nothing
/// changed but the fault counter that counts it, and *cmd untouched: the caller decides (a robot
/// would stop). Cost: one predict and update, one lookup.
/// Pre: obs holds n_obs observations (NULL only with 0). Changes: *self and *cmd on NAV_OK.
nav_status_t nav_runtime_step(nav_runtime_t *self, nav_real_t d_left, nav_real_t d_right,
                              const nav_obs_t *obs, uint32_t n_obs, nav_wheel_cmd_t *cmd);

#ifdef __cplusplus
}
#endif

#endif /* NAV_RUNTIME_H */
