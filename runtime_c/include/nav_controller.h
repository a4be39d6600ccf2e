/// The steering controller of section 3.1 with the camera-speed rule, as runtime_py.controller.
#ifndef NAV_CONTROLLER_H
#define NAV_CONTROLLER_H

#include "nav_real.h"
#include "nav_status.h"

#ifdef __cplusplus
extern "C" {
#endif

/// Controller gains and the robot's geometry (configs/blurnav.toml [controller] and [robot]).
typedef struct nav_controller_params {
    nav_real_t k_heading;       ///< 1/s, omega = k * phi before the camera-speed scaling
    nav_real_t max_turn_rate;   ///< rad/s
    nav_real_t hold_radius;     ///< m, on the final goal hold still this close (by the estimate)
    nav_real_t wheel_base;      ///< m
    nav_real_t camera_offset;   ///< m, camera footprint centre ahead of the wheel axis
    nav_real_t max_wheel_speed; ///< m/s at the rim
    nav_real_t lookahead;       ///< m, steer at the leg's point this far ahead; 0: at the goal
} nav_controller_params_t;

/// Output of one controller step.
typedef struct nav_wheel_cmd {
    nav_real_t v;       ///< forward speed of the axis centre, m/s
    nav_real_t omega;   ///< yaw rate, rad/s, positive left
    nav_real_t v_left;  ///< left rim speed, m/s
    nav_real_t v_right; ///< right rim speed, m/s
} nav_wheel_cmd_t;

/// Drive toward the goal at bearing phi (rad), distance d (m), so that the camera moves at
/// v_target (m/s). final_goal != 0 on the last waypoint. Holds still on the final goal within
/// hold_radius; turns in place if |phi| >= pi/2 or the goal lies inside the tightest turning
/// circle (d < 2 (v_target / max_turn_rate) |sin phi|); else omega = k phi (capped) and (v, omega)
/// scaled together so that |(v, a omega)| = v_target. Wheel speeds scaled down together past
/// max_wheel_speed. Returns NAV_E_ARG (NULL, v_target < 0, bad params) or NAV_E_NONFINITE
/// (*out untouched), else NAV_OK. Constant time.
/// Pre: none (NULL and every value checked). Changes: *out on NAV_OK only. Cost: constant.
nav_status_t nav_steer(const nav_controller_params_t *p, nav_real_t phi, nav_real_t d,
                       nav_real_t v_target, int final_goal, nav_wheel_cmd_t *out);

#ifdef __cplusplus
}
#endif

#endif /* NAV_CONTROLLER_H */
