/* The per-tick work of sim.world.World around the physics (world_tick.h).
 *
 * Each function follows the Python of sim/reference.py expression by expression: the same
 * operands in the same order, Python's min/max and % where it uses them, so the doubles agree
 * bit for bit. Built with -ffp-contract=off (runtime_c/strict.flags): no fused multiply-add. */
#include "world_tick.h"

#include <math.h>
#include <stddef.h>

#define SIM_PI 3.141592653589793 /* math.pi */

/* Python's max(a, b) and min(a, b): the first argument unless the second is strictly beyond */
static double py_max(double a, double b) { return b > a ? b : a; }
static double py_min(double a, double b) { return b < a ? b : a; }

/* Python's float a % m (the result takes the sign of m) */
static double py_mod(double a, double m) {
    double r = fmod(a, m);
    if (r != 0.0) {
        if ((m < 0.0) != (r < 0.0)) {
            r += m;
        }
    } else {
        r = copysign(0.0, m);
    }
    return r;
}

void sim_pose(sim_world_t *w) {
    sim_vect_t p = w->cp.body_get_position(w->body);
    w->x = p.x;
    w->y = p.y;
    w->th = py_mod(w->cp.body_get_angle(w->body) + SIM_PI, 2.0 * SIM_PI) - SIM_PI;
}

int sim_forward_blocked(sim_world_t *w) {
    sim_point_query_info_t info;
    sim_vect_t centre, front;
    double c, s, gx, gy, hl = w->half_length, hw = w->half_width;
    const double offsets[5] = {-hw, -hw / 2.0, 0.0, hw / 2.0, hw};
    size_t k;

    sim_pose(w);
    centre.x = w->x;
    centre.y = w->y;
    /* every probe point lies within `reach` of the centre: no wall there, no probe finds one */
    if (w->cp.space_point_query_nearest(w->space, centre, w->reach, w->wall_filter, &info) ==
        NULL) {
        return 0;
    }
    c = cos(w->th);
    s = sin(w->th);
    for (k = 0; k < 5; ++k) {
        double oy = offsets[k];
        front.x = w->x + c * hl - s * oy;
        front.y = w->y + s * hl + c * oy;
        if (w->cp.space_point_query_nearest(w->space, front, w->stop_distance, w->wall_filter,
                                            &info) == NULL) {
            continue;
        }
        gx = info.gradient.x; /* points away from the wall */
        gy = info.gradient.y;
        if (-(c * gx + s * gy) > 0.0) {
            return 1;
        }
    }
    return 0;
}

/* the grid cell of coordinate `a` along an axis of `n` cells from `origin`, as Python's
 * math.floor gives it, held within [-1, n] before the conversion (no overflow for far poses;
 * the clamping to the grid that follows gives the same cells) */
static int64_t cell_index(double a, double origin, double cell, int64_t n) {
    double f = floor((a - origin) / cell);
    f = py_max(f, -1.0);
    f = py_min(f, (double)n);
    return (int64_t)f;
}

int32_t sim_view(sim_world_t *w) {
    double c, s, half = w->view_half, th;
    int64_t i0, i1, j0, j1, i, k, candidates = 0;
    uint32_t n = 0;
    sim_vect_t vel;

    sim_pose(w);
    vel = w->cp.body_get_velocity(w->body);
    th = w->cp.body_get_angle(w->body);
    w->v = vel.x * cos(th) + vel.y * sin(th);
    w->w = w->cp.body_get_angular_velocity(w->body);
    if (!(isfinite(w->x) && isfinite(w->y))) {
        return -2;
    }
    c = cos(w->th);
    s = sin(w->th);
    i0 = cell_index(w->x - half, w->ox, w->cell, w->grid_rows);
    j0 = cell_index(w->y - half, w->oy, w->cell, w->grid_cols);
    i1 = cell_index(w->x + half, w->ox, w->cell, w->grid_rows);
    j1 = cell_index(w->y + half, w->oy, w->cell, w->grid_cols);
    i0 = i0 < 0 ? 0 : i0;
    j0 = j0 < 0 ? 0 : j0;
    i1 = i1 > w->grid_rows - 1 ? w->grid_rows - 1 : i1;
    j1 = j1 > w->grid_cols - 1 ? w->grid_cols - 1 : j1;
    if (i0 > i1 || j0 > j1) {
        return -1;
    }
    for (i = i0; i <= i1; ++i) {
        int64_t a = w->start[i * w->grid_cols + j0], b = w->start[i * w->grid_cols + j1 + 1];
        candidates += b - a;
        for (k = a; k < b; ++k) {
            int64_t m = w->sorted[k];
            double lx = w->positions[2 * m], ly = w->positions[2 * m + 1];
            double dx = lx - w->x, dy = ly - w->y;
            double fx = c * dx + s * dy, fy = -s * dx + c * dy;
            if (fabs(fx - w->camera_offset) <= w->camera_depth / 2.0 &&
                fabs(fy) <= w->camera_width / 2.0) {
                if (n == w->capacity) {
                    return -3;
                }
                w->view_x[n] = lx;
                w->view_y[n] = ly;
                w->fx[n] = fx;
                w->fy[n] = fy;
                ++n;
            }
        }
    }
    return candidates == 0 ? -1 : (int32_t)n;
}

uint32_t sim_detect(sim_world_t *w, uint32_t n, double p_detect, double range_std,
                    double bearing_std, int sort) {
    uint32_t i, m = 0;
    for (i = 0; i < n; ++i) {
        double range = hypot(w->fx[i], w->fy[i]) + range_std * w->noise[2 * i];
        if (w->u[i] < p_detect && range >= 0.0) { /* a distance is never negative: not reported */
            double *row = w->rows + 4 * m;
            row[0] = w->view_x[i];
            row[1] = w->view_y[i];
            row[2] = range;
            row[3] = w->bearing[i] + bearing_std * w->noise[2 * i + 1];
            ++m;
        }
    }
    if (sort) { /* insertion sort by range: stable, as numpy's argsort(kind="stable") */
        for (i = 1; i < m; ++i) {
            double key[4];
            uint32_t j = i, q;
            for (q = 0; q < 4; ++q) {
                key[q] = w->rows[4 * i + q];
            }
            while (j > 0 && w->rows[4 * (j - 1) + 2] > key[2]) {
                for (q = 0; q < 4; ++q) {
                    w->rows[4 * j + q] = w->rows[4 * (j - 1) + q];
                }
                --j;
            }
            for (q = 0; q < 4; ++q) {
                w->rows[4 * j + q] = key[q];
            }
        }
    }
    return m;
}

void sim_substeps(sim_world_t *w, double cmd_l, double cmd_r, double rel_l, double rel_r,
                  double add_l, double add_r) {
    double h = w->dt / (double)w->substeps, b = w->wheel_base;
    double dv_max = w->max_accel * h, dw_max = w->max_rot_accel * h;
    double v_cmd = 0.5 * (cmd_l + cmd_r), w_cmd = (cmd_r - cmd_l) / b;
    double wl = w->wheel_l, wr = w->wheel_r;
    double slip_l = 1.0 + rel_l, slip_r = 1.0 + rel_r;
    double add_speed_l = add_l / w->dt, add_speed_r = add_r / w->dt;
    double travel_l = 0.0, travel_r = 0.0;
    sim_vect_t before = w->cp.body_get_position(w->body), after;
    int32_t k;

    for (k = 0; k < w->substeps; ++k) {
        /* the drive limits translational and rotational acceleration separately */
        double v_now = 0.5 * (wl + wr), w_now = (wr - wl) / b;
        double contact_l, contact_r, v, rate, th, dx, dy;
        sim_vect_t vel;
        v_now += py_min(dv_max, py_max(-dv_max, v_cmd - v_now));
        w_now += py_min(dw_max, py_max(-dw_max, w_cmd - w_now));
        wl = v_now - 0.5 * w_now * b;
        wr = v_now + 0.5 * w_now * b;
        travel_l += wl * h;
        travel_r += wr * h;
        contact_l = wl * w->scale_l * slip_l + add_speed_l;
        contact_r = wr * w->scale_r * slip_r + add_speed_r;
        v = 0.5 * (contact_l + contact_r);
        rate = (contact_r - contact_l) / b;
        th = w->cp.body_get_angle(w->body);
        vel.x = v * cos(th);
        vel.y = v * sin(th);
        w->cp.body_set_velocity(w->body, vel);
        w->cp.body_set_angular_velocity(w->body, rate);
        w->cp.space_step(w->space, h);
        after = w->cp.body_get_position(w->body);
        dx = after.x - before.x;
        dy = after.y - before.y;
        w->distance += sqrt(dx * dx + dy * dy);
        before = after;
    }
    w->wheel_l = wl;
    w->wheel_r = wr;
    w->travel_l = travel_l;
    w->travel_r = travel_r;
}

void sim_step(sim_world_t *w, double v_left, double v_right, double rel_l, double rel_r,
              double add_l, double add_r) {
    double vmax = w->max_wheel_speed;
    double cmd_l = py_min(py_max(v_left, -vmax), vmax);
    double cmd_r = py_min(py_max(v_right, -vmax), vmax);
    double v_cmd = 0.5 * (cmd_l + cmd_r);
    int blocked = sim_forward_blocked(w);
    int pushing = blocked && v_cmd > 0.0;
    if (pushing && w->hold_left <= 0.0) {
        if (!w->blocked_prev) {
            w->stops += 1;
            w->hold_left = w->stop_hold_s;
        } else if (w->stop_refire_s > 0.0) {
            /* pushed at the wall for stop_refire_s since the reaction ended: it fires again */
            if (w->pushed_s >= w->stop_refire_s - 1e-9) {
                w->stops += 1;
                w->hold_left = w->stop_hold_s;
            } else {
                w->pushed_s += w->dt;
            }
        }
    }
    if (!pushing || w->hold_left > 0.0) {
        w->pushed_s = 0.0;
    }
    w->blocked_prev = pushing;
    if (w->hold_left > 0.0) {
        /* the stop reaction owns the motors: back off straight, slowly */
        cmd_l = cmd_r = -w->stop_backoff_speed;
    } else if (blocked && v_cmd > 0.0) {
        /* toward a wall: forward motion removed, rotation kept */
        double half_diff = 0.5 * (cmd_r - cmd_l);
        cmd_l = -half_diff;
        cmd_r = half_diff;
    }
    w->hold_left = py_max(0.0, w->hold_left - w->dt);
    sim_substeps(w, cmd_l, cmd_r, rel_l, rel_r, add_l, add_r);
    w->t += w->dt;
}
