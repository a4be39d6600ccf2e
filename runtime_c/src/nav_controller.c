#include "nav_controller.h"

#include <stddef.h>

nav_status_t nav_steer(const nav_controller_params_t *p, nav_real_t phi, nav_real_t d,
                       nav_real_t v_target, int final_goal, nav_wheel_cmd_t *out)
{
    nav_real_t v, omega, half, vl, vr, peak;
    const nav_real_t a = p != NULL ? p->camera_offset : NAV_R(0.0);
    if (p == NULL || out == NULL) {
        return NAV_E_ARG;
    }
    if (!isfinite(phi) || !isfinite(d) || !isfinite(v_target)) {
        return NAV_E_NONFINITE;
    }
    if (v_target < NAV_R(0.0) || !(p->max_turn_rate > NAV_R(0.0)) ||
        !(p->max_wheel_speed > NAV_R(0.0)) || !(p->wheel_base > NAV_R(0.0))) {
        return NAV_E_ARG;
    }
    if (final_goal != 0 && d <= p->hold_radius) {
        v = NAV_R(0.0);
        omega = NAV_R(0.0);
    } else if (nav_fabs(phi) >= NAV_R(0.5) * NAV_PI ||
               d < NAV_R(2.0) * (v_target / p->max_turn_rate) * nav_fabs(nav_sin(phi))) {
        /* turn in place; the camera then moves at a |omega| = v_target */
        const nav_real_t rate = a > NAV_R(0.0) ? v_target / a : p->max_turn_rate;
        v = NAV_R(0.0);
        omega = rate < p->max_turn_rate ? rate : p->max_turn_rate;
        omega = nav_copysign(omega, phi);
    } else {
        nav_real_t omega_des = p->k_heading * phi, norm, s;
        if (omega_des > p->max_turn_rate) {
            omega_des = p->max_turn_rate;
        } else if (omega_des < -p->max_turn_rate) {
            omega_des = -p->max_turn_rate;
        }
        norm = nav_hypot(v_target, a * omega_des);
        s = norm > NAV_R(0.0) ? v_target / norm : NAV_R(0.0);
        v = s * v_target;
        omega = s * omega_des;
    }
    half = NAV_R(0.5) * omega * p->wheel_base;
    vl = v - half;
    vr = v + half;
    peak = nav_fabs(vl) > nav_fabs(vr) ? nav_fabs(vl) : nav_fabs(vr);
    if (peak > p->max_wheel_speed) {
        const nav_real_t k = p->max_wheel_speed / peak;
        v *= k;
        omega *= k;
        vl *= k;
        vr *= k;
    }
    out->v = v;
    out->omega = omega;
    out->v_left = vl;
    out->v_right = vr;
    return NAV_OK;
}
