#include "nav_runtime.h"

#include <stddef.h>

/* bearing (eq. 8, wrapped) and distance of the point (gx, gy) from the pose x */
static void toward(const nav_real_t *x, nav_real_t gx, nav_real_t gy, nav_real_t *phi,
                   nav_real_t *d)
{
    *d = nav_hypot(gx - x[0], gy - x[1]);
    *phi = nav_wrap(nav_atan2(gy - x[1], gx - x[0]) - x[2]);
}

nav_status_t nav_runtime_init(nav_runtime_t *self, const nav_runtime_params_t *params,
                              const nav_real_t (*waypoints)[2], const nav_real_t *rooms,
                              uint32_t n_waypoints, const nav_real_t x0[3],
                              const nav_real_t P0[9])
{
    nav_status_t st;
    nav_policy_t policy;
    uint32_t i;
    int by_room;
    if (self == NULL || params == NULL || waypoints == NULL || n_waypoints < 1u ||
        n_waypoints > (uint32_t)NAV_MAX_WAYPOINTS || params->decision_ticks < 1u ||
        !(params->waypoint_reach > NAV_R(0.0)) || !(params->controller.lookahead >= NAV_R(0.0))) {
        return NAV_E_ARG;
    }
    for (i = 0; i < n_waypoints; ++i) {
        if (!isfinite(waypoints[i][0]) || !isfinite(waypoints[i][1])) {
            return NAV_E_NONFINITE;
        }
    }
    /* checks first, writes after: a refused init leaves *self as it was */
    st = nav_policy_init(&policy, params->policy);
    if (st != NAV_OK) {
        return st;
    }
    by_room = (policy.features & NAV_POLICY_F_ROOM) != 0u;
    if (by_room) {
        if (rooms == NULL) {
            return NAV_E_ARG;
        }
        for (i = 0; i < n_waypoints; ++i) {
            if (!isfinite(rooms[i])) {
                return NAV_E_NONFINITE;
            }
            if (!(rooms[i] > NAV_R(0.0))) {
                return NAV_E_RANGE;
            }
        }
    }
    st = nav_ukf_init(&self->ukf, &params->ukf, x0, P0); /* changes nothing when it refuses */
    if (st != NAV_OK) {
        return st;
    }
    self->policy = policy;
    for (i = 0; i < n_waypoints; ++i) {
        self->waypoints[i][0] = waypoints[i][0];
        self->waypoints[i][1] = waypoints[i][1];
        self->h_shift[i] = by_room ? nav_log(rooms[i]) : NAV_R(0.0);
    }
    self->p = *params;
    self->start[0] = x0[0];
    self->start[1] = x0[1];
    self->n_waypoints = n_waypoints;
    self->goal_index = 0u;
    self->ticks = 0u;
    self->v_target = 0.0f;
    self->d = self->phi = self->h = self->h_feature = NAV_R(0.0);
    self->last = 0u;
    self->ready = 1u;
    return NAV_OK;
}

nav_status_t nav_runtime_step(nav_runtime_t *self, nav_real_t d_left, nav_real_t d_right,
                              const nav_obs_t *obs, uint32_t n_obs, nav_wheel_cmd_t *cmd)
{
    nav_status_t st;
    nav_real_t gx, gy, phi, d;
    const nav_real_t *x;
    int final_goal;
    if (self == NULL || cmd == NULL) {
        return NAV_E_ARG;
    }
    if (self->ready != 1u) {
        return NAV_E_NOT_READY;
    }
    /* every input checked before the predict changes anything: a refusal changes only the
       counter that counts it (nav_runtime.h) */
    st = nav_ukf_check_inputs(&self->ukf, d_left, d_right, obs, n_obs);
    if (st != NAV_OK) {
        return st;
    }
    st = nav_ukf_predict(&self->ukf, d_left, d_right);
    if (st != NAV_OK) {
        return st;
    }
    st = nav_ukf_update(&self->ukf, obs, n_obs);
    if (st != NAV_OK) {
        return st;
    }
    x = self->ukf.x;
    /* waypoint switching on the estimate */
    while (self->goal_index + 1u < self->n_waypoints &&
           nav_hypot(self->waypoints[self->goal_index][0] - x[0],
                     self->waypoints[self->goal_index][1] - x[1]) <= self->p.waypoint_reach) {
        self->goal_index++;
    }
    final_goal = self->goal_index + 1u == self->n_waypoints;
    gx = self->waypoints[self->goal_index][0];
    gy = self->waypoints[self->goal_index][1];
    /* features, eqs. 7-9 */
    toward(x, gx, gy, &self->phi, &self->d);
    st = nav_ukf_entropy(&self->ukf, &self->h);
    if (st != NAV_OK) {
        return st;
    }
    self->h_feature = self->h - self->h_shift[self->goal_index];
    self->last = final_goal ? 1u : 0u;
    if (self->ticks % self->p.decision_ticks == 0u) {
        float v;
        st = nav_policy_lookup(&self->policy, (float)self->d, (float)self->phi,
                               (float)self->h_feature, self->last, &v);
        if (st != NAV_OK) {
            return st;
        }
        self->v_target = v;
    }
    self->ticks++;
    phi = self->phi;
    d = self->d;
    if (self->p.controller.lookahead > NAV_R(0.0)) {
        /* steer at the leg's point lookahead ahead of the estimate's projection onto it, the
           goal once that point passes it (runtime_py.controller.steer_target) */
        const nav_real_t *a =
            self->goal_index > 0u ? self->waypoints[self->goal_index - 1u] : self->start;
        const nav_real_t ux = gx - a[0], uy = gy - a[1], l2 = ux * ux + uy * uy;
        if (l2 > NAV_R(0.0)) {
            const nav_real_t t = ((x[0] - a[0]) * ux + (x[1] - a[1]) * uy) / l2 +
                                 self->p.controller.lookahead / nav_sqrt(l2);
            if (t < NAV_R(1.0)) {
                gx = a[0] + t * ux;
                gy = a[1] + t * uy;
            }
        }
        toward(x, gx, gy, &phi, &d);
    }
    return nav_steer(&self->p.controller, phi, d, (nav_real_t)self->v_target, final_goal, cmd);
}
