/* The per-tick work of sim.world.World around the physics: the substeps of one control period,
 * the obstacle probe and the camera footprint query, in C.
 *
 * The physics stays pymunk's: chipmunk is reached through the function pointers of
 * sim_chipmunk_t, which sim/world.py takes from pymunk's own cffi module, so nothing is linked
 * twice and the space is the one pymunk built. Every expression repeats the Python float
 * arithmetic of sim/reference.py in the same order (IEEE double, no contraction), so a World and
 * a ReferenceWorld of one seed take bit-identical steps.
 */
#ifndef SIM_WORLD_TICK_H
#define SIM_WORLD_TICK_H

#include <stdint.h>

/* chipmunk's cpVect, cpShapeFilter and cpPointQueryInfo, field for field (sim/world.py checks
 * their sizes and offsets against pymunk's declarations before it fills the pointers) */
typedef struct sim_vect {
    double x, y;
} sim_vect_t;

typedef struct sim_shape_filter {
    uintptr_t group;
    unsigned int categories, mask;
} sim_shape_filter_t;

typedef struct sim_point_query_info {
    const void *shape;
    sim_vect_t point;
    double distance;
    sim_vect_t gradient;
} sim_point_query_info_t;

typedef struct sim_chipmunk {
    double (*body_get_angle)(const void *body);
    double (*body_get_angular_velocity)(const void *body);
    sim_vect_t (*body_get_position)(const void *body);
    sim_vect_t (*body_get_velocity)(const void *body);
    void (*body_set_velocity)(void *body, sim_vect_t v);
    void (*body_set_angular_velocity)(void *body, double w);
    void (*space_step)(void *space, double dt);
    const void *(*space_point_query_nearest)(void *space, sim_vect_t point, double max_distance,
                                             sim_shape_filter_t filter,
                                             sim_point_query_info_t *out);
} sim_chipmunk_t;

typedef struct sim_world {
    sim_chipmunk_t cp;
    void *space, *body;
    sim_shape_filter_t wall_filter;

    /* landmarks bucketed in square cells (CSR): sim.landmarks.LandmarkMap's arrays */
    const double *positions; /* n x 2 */
    const int64_t *sorted, *start;
    int64_t grid_rows, grid_cols;
    double ox, oy, cell;

    /* constants of the robot and the world */
    double view_half, camera_offset, camera_depth, camera_width;
    double half_length, half_width, stop_distance, reach;
    double dt, max_accel, max_rot_accel, wheel_base, scale_l, scale_r;
    int32_t substeps;
    /* the obstacle stop's constants (sim_step) */
    double max_wheel_speed, stop_hold_s, stop_refire_s, stop_backoff_speed;

    /* state of sim_step: simulated time, the stop reaction's time left, the time pushed at a
     * wall since the reaction ended, whether the last period pushed, the stops so far */
    double t, hold_left, pushed_s;
    int32_t blocked_prev, stops;

    /* state: wheel rim speeds, the last period's encoder travel, the odometer of the true path */
    double wheel_l, wheel_r, travel_l, travel_r, distance;
    /* outputs of sim_pose and sim_view */
    double x, y, th, v, w;

    /* camera buffers of `capacity` landmarks (sim/world.py owns them): the footprint's
     * landmarks (map x, map y, robot-frame x, y), the draws and bearings it fills, the rows */
    uint32_t capacity;
    double *view_x, *view_y, *fx, *fy, *u, *noise, *bearing, *rows;
} sim_world_t;

/* The true pose into x, y and th (wrapped to [-pi, pi) as Python's % wraps it). */
void sim_pose(sim_world_t *w);

/* 1 when a wall is within stop_distance of the front edge and the heading points toward it. */
int sim_forward_blocked(sim_world_t *w);

/* The landmarks in the camera footprint at the true pose, in the grid's order, into view_x,
 * view_y, fx, fy; the forward speed and yaw rate into v, w. Returns their number, or -1 when no
 * grid cell of the footprint's box holds a landmark, -2 for a non-finite pose, -3 when more
 * than `capacity` landmarks are in view. */
int32_t sim_view(sim_world_t *w);

/* Of the n landmarks of the last sim_view, those with u[i] < p_detect as rows (map x, map y,
 * range + noise, bearing + noise), range = hypot(fx, fy) and bearing as filled in by the caller;
 * a row whose noisy range is negative is not reported (a distance is not negative). Nearest
 * first (a stable sort) when `sort` is set. Returns the number of rows. */
uint32_t sim_detect(sim_world_t *w, uint32_t n, double p_detect, double range_std,
                    double bearing_std, int sort);

/* One control period of `substeps` physics steps toward the commanded rim speeds, with this
 * period's relative slip and additive travel error per wheel. */
void sim_substeps(sim_world_t *w, double cmd_l, double cmd_r, double rel_l, double rel_r,
                  double add_l, double add_r);

/* One control period as sim/reference.py's ReferenceWorld.step: the commanded rim speeds
 * clamped to max_wheel_speed, the obstacle stop (a stop reaction backs off for stop_hold_s; it
 * fires again after stop_refire_s of pushing, when that is > 0), the substeps with this
 * period's slip, and t advanced by dt. The commands are finite (the caller checks). */
void sim_step(sim_world_t *w, double v_left, double v_right, double rel_l, double rel_r,
              double add_l, double add_r);

#endif
