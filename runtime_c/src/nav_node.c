#include "nav_node.h"

#include <math.h>
#include <stddef.h>
#include <string.h>

#include "nav_can.h" /* generated from protocol/blurnav.dbc by cantools (runtime_c/codec) */

#define POS_SCALE NAV_R(1.0e-5) /* m per raw unit of WHEEL_FB_x.Position */
#define NO_SEQ 16u

/* NAV_STATUS.VTarget's raw value (0.01 m/s per bit, 0..255): the codec's encoder rounds the same
   way but converts through double and uint64_t, which on a single-precision FPU links a
   soft-float double library (about 1.5 KiB); a target beyond the signal's range saturates
   instead of wrapping. */
static uint8_t v_target_raw(float v)
{
    float r = roundf(v / 0.01f);
    return r <= 0.0f ? 0u : r >= 255.0f ? 255u : (uint8_t)r;
}

static nav_status_t refuse_range(nav_node_t *self)
{
    self->counters.out_of_range++;
    return NAV_E_RANGE;
}

static void reset_mission_and_links(nav_node_t *self)
{
    uint32_t i;
    self->have_start = 0u;
    self->wp_mask = 0u;
    self->wp_last = 0u;
    for (i = 0u; i < 2u; i++) {
        (void)nav_e2e_rx_init(&self->fb_rx[i], self->p.max_delta_counter);
        (void)nav_e2e_tx_init(&self->cmd_tx[i]);
        self->pos_raw[i] = 0;
        self->used_raw[i] = 0;
        self->pos_valid[i] = 0u;
        self->fresh[i] = 0u;
    }
    self->missing_ticks = 0u;
    self->recover_ticks = 0u;
    self->obs_seq = NO_SEQ;
    self->obs_mask = 0u;
    self->n_obs_ready = 0u;
    self->frame_end = 0u;
    self->sync_tick = 0u;
    self->epoch = 0u;
    self->synced = 0u;
    self->cmd.v = self->cmd.omega = self->cmd.v_left = self->cmd.v_right = NAV_R(0.0);
}

nav_status_t nav_node_init(nav_node_t *self, const nav_node_params_t *params)
{
#if NAV_CIA402
    nav_cia402_t cia; /* checked here, copied in once nothing can refuse */
#endif
    if (self == NULL || params == NULL || params->max_delta_counter < 1u ||
        params->max_delta_counter > 14u || params->feedback_timeout_ticks < 1u ||
        params->feedback_recover_ticks < 1u ||
        (params->motor_profile != NAV_MOTOR_BLURNAV &&
         (NAV_CIA402 == 0 || params->motor_profile != NAV_MOTOR_CIA402))) {
        return NAV_E_ARG; /* NAV_MOTOR_CIA402 too, when built without the profile */
    }
#if NAV_CIA402
    (void)memset(&cia, 0, sizeof(cia));
    if (params->motor_profile == NAV_MOTOR_CIA402 &&
        nav_cia402_init(&cia, &params->cia402) != NAV_OK) {
        return NAV_E_ARG;
    }
#endif
    (void)memset(self, 0, sizeof(*self));
    self->p = *params;
    self->pos_scale = POS_SCALE;
#if NAV_CIA402
    self->cia = cia;
    if (params->motor_profile == NAV_MOTOR_CIA402) {
        self->pos_scale = NAV_R(1.0) / params->cia402.counts_per_m;
    }
#endif
    reset_mission_and_links(self);
    self->policy_status = nav_policy_check(params->runtime.policy);
    self->mode = self->policy_status == NAV_OK ? NAV_MODE_WAIT_MISSION
                                                          : NAV_MODE_REFUSED;
    self->ready = 1u;
    return NAV_OK;
}

/* A protected frame's E2E data ID: its CAN ID and the epoch of the last SYNC, so that the CRC
 * of a frame recorded in another epoch (another run, or before the Tick wrapped) fails. */
static uint16_t data_id(const nav_node_t *self, uint32_t can_id)
{
    return (uint16_t)((can_id ^ self->epoch) & 0xFFFFu);
}

static nav_status_t check_e2e(nav_node_t *self, nav_e2e_rx_t *rx, const nav_can_frame_t *f)
{
    nav_e2e_result_t r = NAV_E2E_OK;
    (void)nav_e2e_check(rx, data_id(self, f->id), f->data, f->len, &r);
    switch (r) {
    case NAV_E2E_OK:
        return NAV_OK;
    case NAV_E2E_WRONG_LENGTH:
        self->counters.wrong_length++;
        return NAV_E_RANGE;
    case NAV_E2E_BAD_CRC:
        self->counters.bad_crc++;
        return NAV_E_CRC;
    case NAV_E2E_REPEATED:
        self->counters.repeated++;
        return NAV_E_STALE;
    default:
        self->counters.wrong_seq++;
        return NAV_E_STALE;
    }
}

static nav_status_t rx_feedback(nav_node_t *self, uint32_t wheel, const nav_can_frame_t *f)
{
    struct nav_can_wheel_fb_l_t m; /* the left and right layouts are the same */
    nav_status_t st = check_e2e(self, &self->fb_rx[wheel], f);
    if (st != NAV_OK) {
        return st;
    }
    if (nav_can_wheel_fb_l_unpack(&m, f->data, f->len) != 0 ||
        !nav_can_wheel_fb_l_position_is_in_range(m.position)) {
        return refuse_range(self);
    }
    if (self->synced == 0u || m.tick != (uint16_t)self->sync_tick) {
        /* not an answer to the last SYNC: a late or replayed report is not used and does not
         * count as fresh (the position is cumulative, so the next fresh one loses nothing) */
        self->counters.late_frames++;
        return NAV_E_STALE;
    }
    self->pos_raw[wheel] = m.position;
    if (self->pos_valid[wheel] == 0u) {
        self->used_raw[wheel] = m.position; /* the first report is the reference */
        self->pos_valid[wheel] = 1u;
    }
    self->fresh[wheel] = 1u;
    return NAV_OK;
}

#if NAV_CIA402
static nav_status_t rx_drive(nav_node_t *self, const nav_can_frame_t *f)
{
    uint32_t i;
    nav_status_t st = nav_cia402_rx(&self->cia, f);
    if (st == NAV_E_RANGE) {
        self->counters.wrong_length++; /* the only refusal of a frame it owns */
    }
    for (i = 0u; i < 2u; i++) {
        int32_t pos = 0;
        if (nav_cia402_take_position(&self->cia, i, &pos) != 0) {
            self->pos_raw[i] = pos;
            if (self->pos_valid[i] == 0u) {
                self->used_raw[i] = pos; /* the first report is the reference */
                self->pos_valid[i] = 1u;
            }
            self->fresh[i] = 1u;
        }
    }
    return st;
}
#endif

static nav_status_t rx_obs(nav_node_t *self, const nav_can_frame_t *f)
{
    struct nav_can_cam_obs_t m;
    nav_obs_t *o;
    if (f->len != NAV_CAN_CAM_OBS_LENGTH) {
        self->counters.wrong_length++;
        return NAV_E_RANGE;
    }
    (void)nav_can_cam_obs_unpack(&m, f->data, f->len);
    if (!nav_can_cam_obs_map_x_is_in_range(m.map_x) || !nav_can_cam_obs_map_y_is_in_range(m.map_y) ||
        !nav_can_cam_obs_range_is_in_range(m.range) ||
        !nav_can_cam_obs_bearing_is_in_range(m.bearing) || !nav_can_cam_obs_index_is_in_range(m.index)) {
        return refuse_range(self);
    }
    if ((uint32_t)m.seq != self->obs_seq) {
        if (self->obs_seq != NO_SEQ) {
            self->counters.obs_frames_dropped++; /* its end marker never came */
        }
        self->obs_seq = m.seq;
        self->obs_mask = 0u;
    }
    o = &self->obs_buf[m.index];
    o->lx = (nav_real_t)nav_can_cam_obs_map_x_decode(m.map_x);
    o->ly = (nav_real_t)nav_can_cam_obs_map_y_decode(m.map_y);
    o->range = (nav_real_t)nav_can_cam_obs_range_decode(m.range);
    o->bearing = (nav_real_t)nav_can_cam_obs_bearing_decode(m.bearing);
    self->obs_mask |= 1u << m.index;
    return NAV_OK;
}

static nav_status_t rx_frame_end(nav_node_t *self, const nav_can_frame_t *f)
{
    struct nav_can_cam_frame_end_t m;
    uint32_t want, i;
    if (f->len != NAV_CAN_CAM_FRAME_END_LENGTH) {
        self->counters.wrong_length++;
        return NAV_E_RANGE;
    }
    (void)nav_can_cam_frame_end_unpack(&m, f->data, f->len);
    if (!nav_can_cam_frame_end_count_is_in_range(m.count)) {
        return refuse_range(self);
    }
    want = (1u << m.count) - 1u;
    if (m.count == 0u) {
        self->n_obs_ready = 0u; /* a frame without landmarks */
    } else if ((uint32_t)m.seq == self->obs_seq && self->obs_mask == want) {
        for (i = 0u; i < m.count; i++) {
            self->obs_ready[i] = self->obs_buf[i];
        }
        self->n_obs_ready = m.count;
    } else {
        self->counters.obs_frames_dropped++;
        self->n_obs_ready = 0u;
    }
    self->obs_seq = NO_SEQ;
    self->obs_mask = 0u;
    self->frame_end = 1u;
    return NAV_OK;
}

static nav_status_t try_start(nav_node_t *self)
{
    nav_status_t st;
    uint32_t n = self->wp_last;
    if (self->mode != NAV_MODE_WAIT_MISSION || self->have_start == 0u || n == 0u ||
        self->wp_mask != ((1u << n) - 1u)) {
        return NAV_OK;
    }
    st = nav_runtime_init(&self->rt, &self->p.runtime, (const nav_real_t(*)[2])self->wp,
                          self->wp_room, n, self->start, self->p.P0);
    if (st != NAV_OK) {
        self->mode = NAV_MODE_REFUSED;
        return st;
    }
    self->mode = NAV_MODE_RUN;
    return NAV_OK;
}

static nav_status_t rx_mission(nav_node_t *self, const nav_can_frame_t *f)
{
    if (f->len != 8u) {
        self->counters.wrong_length++;
        return NAV_E_RANGE;
    }
    if (self->mode != NAV_MODE_WAIT_MISSION) {
        return NAV_OK; /* repeats of the mission while driving are ignored */
    }
    if (f->id == NAV_CAN_MISSION_START_FRAME_ID) {
        struct nav_can_mission_start_t m;
        (void)nav_can_mission_start_unpack(&m, f->data, f->len);
        if (!nav_can_mission_start_x_is_in_range(m.x) || !nav_can_mission_start_y_is_in_range(m.y) ||
            !nav_can_mission_start_theta_is_in_range(m.theta)) {
            return refuse_range(self);
        }
        self->start[0] = (nav_real_t)nav_can_mission_start_x_decode(m.x);
        self->start[1] = (nav_real_t)nav_can_mission_start_y_decode(m.y);
        self->start[2] = (nav_real_t)nav_can_mission_start_theta_decode(m.theta);
        self->have_start = 1u;
    } else {
        struct nav_can_waypoint_t m;
        (void)nav_can_waypoint_unpack(&m, f->data, f->len);
        if (!nav_can_waypoint_x_is_in_range(m.x) || !nav_can_waypoint_y_is_in_range(m.y) ||
            !nav_can_waypoint_index_is_in_range(m.index) ||
            !nav_can_waypoint_room_is_in_range(m.room) ||
            (uint32_t)m.index >= (uint32_t)NAV_MAX_WAYPOINTS) {
            return refuse_range(self);
        }
        self->wp[m.index][0] = (nav_real_t)nav_can_waypoint_x_decode(m.x);
        self->wp[m.index][1] = (nav_real_t)nav_can_waypoint_y_decode(m.y);
        self->wp_room[m.index] = (nav_real_t)nav_can_waypoint_room_decode(m.room);
        self->wp_mask |= 1u << m.index;
        if (m.last != 0u) {
            self->wp_last = (uint32_t)m.index + 1u;
            self->wp_mask &= (1u << self->wp_last) - 1u;
        }
    }
    (void)try_start(self);
    return NAV_OK;
}

nav_status_t nav_node_rx(nav_node_t *self, const nav_can_frame_t *frame)
{
    if (self == NULL || frame == NULL) {
        return NAV_E_ARG;
    }
    if (self->ready != 1u) {
        return NAV_E_NOT_READY;
    }
    self->counters.rx_frames++;
    if (frame->len > 8u) {
        self->counters.wrong_length++;
        return NAV_E_RANGE;
    }
#if NAV_CIA402
    if (self->p.motor_profile == NAV_MOTOR_CIA402) {
        if (nav_cia402_owns(&self->cia, frame->id) != 0) {
            return rx_drive(self, frame);
        }
        if (frame->id == NAV_CAN_WHEEL_FB_L_FRAME_ID || frame->id == NAV_CAN_WHEEL_FB_R_FRAME_ID) {
            self->counters.unknown_id++; /* not this profile's */
            return NAV_E_RANGE;
        }
        if (frame->id == NAV_CAN_SYNC_FRAME_ID) { /* CiA 301's SYNC: no data or its counter */
            if (frame->len > 1u) {
                self->counters.wrong_length++;
                return NAV_E_RANGE;
            }
            self->sync_tick = frame->len == 1u ? frame->data[0] : (self->sync_tick + 1u) & 0xFFFFu;
            self->epoch = 0u; /* no protected frame in this profile */
            self->synced = 1u;
            self->frame_end = 0u;
            return NAV_OK;
        }
    }
#endif
    switch (frame->id) {
    case NAV_CAN_SYNC_FRAME_ID: {
        struct nav_can_sync_t m;
        if (frame->len != NAV_CAN_SYNC_LENGTH) {
            self->counters.wrong_length++;
            return NAV_E_RANGE;
        }
        (void)nav_can_sync_unpack(&m, frame->data, frame->len);
        self->sync_tick = m.tick;
        self->epoch = m.epoch;
        self->synced = 1u;
        self->frame_end = 0u;
        return NAV_OK;
    }
    case NAV_CAN_WHEEL_FB_L_FRAME_ID:
        return rx_feedback(self, 0u, frame);
    case NAV_CAN_WHEEL_FB_R_FRAME_ID:
        return rx_feedback(self, 1u, frame);
    case NAV_CAN_CAM_OBS_FRAME_ID:
        return rx_obs(self, frame);
    case NAV_CAN_CAM_FRAME_END_FRAME_ID:
        return rx_frame_end(self, frame);
    case NAV_CAN_MISSION_START_FRAME_ID:
    case NAV_CAN_WAYPOINT_FRAME_ID:
        return rx_mission(self, frame);
    default:
        self->counters.unknown_id++;
        return NAV_E_RANGE;
    }
}

static uint8_t sat8(uint32_t n)
{
    return n > 255u ? (uint8_t)255u : (uint8_t)n;
}

static void pack_command(nav_node_t *self, uint32_t wheel, nav_real_t speed, int enable,
                         nav_can_frame_t *out)
{
    struct nav_can_motor_cmd_l_t m; /* the left and right layouts are the same */
    float s = (float)speed;
    (void)nav_can_motor_cmd_l_init(&m);
    if (!nav_can_motor_cmd_l_wheel_speed_is_in_phys_range(s)) {
        s = 0.0f; /* the controller caps at max_wheel_speed; anything else is a fault: stop */
        enable = 0;
    }
    m.enable = enable != 0 ? 1u : 0u;
    m.wheel_speed = nav_can_motor_cmd_l_wheel_speed_encode(enable != 0 ? s : 0.0f);
    m.tick = (uint16_t)self->sync_tick;
    out->id = wheel == 0u ? NAV_CAN_MOTOR_CMD_L_FRAME_ID : NAV_CAN_MOTOR_CMD_R_FRAME_ID;
    out->len = NAV_CAN_MOTOR_CMD_L_LENGTH;
    (void)nav_can_motor_cmd_l_pack(out->data, &m, sizeof(out->data));
    (void)nav_e2e_protect(&self->cmd_tx[wheel], data_id(self, out->id), out->data);
}

/* now - before of a position counter that wraps as a 32-bit two's-complement integer */
static int32_t travel_raw(int32_t now, int32_t before)
{
    uint32_t d = (uint32_t)now - (uint32_t)before;
    return d <= 0x7FFFFFFFu ? (int32_t)d : -(int32_t)(0xFFFFFFFFu - d) - 1;
}

static void update_feedback_health(nav_node_t *self)
{
    int both = self->fresh[0] != 0u && self->fresh[1] != 0u;
    self->fresh[0] = self->fresh[1] = 0u;
    if (both) {
        self->missing_ticks = 0u;
    } else {
        self->missing_ticks++;
    }
    if (self->mode == NAV_MODE_RUN &&
        self->missing_ticks >= self->p.feedback_timeout_ticks) {
        self->mode = NAV_MODE_FEEDBACK_LOST;
        self->counters.feedback_faults++;
        self->recover_ticks = 0u;
    } else if (self->mode == NAV_MODE_FEEDBACK_LOST) {
        self->recover_ticks = both ? self->recover_ticks + 1u : 0u;
        if (self->recover_ticks >= self->p.feedback_recover_ticks) {
            self->mode = NAV_MODE_RUN;
        }
    }
}

int nav_node_window_complete(const nav_node_t *self)
{
    if (self == NULL || self->ready != 1u || self->synced == 0u) {
        return 0;
    }
    if (self->mode == NAV_MODE_WAIT_MISSION || self->mode == NAV_MODE_REFUSED) {
        return 0;
    }
    return self->fresh[0] != 0u && self->fresh[1] != 0u && self->frame_end != 0u;
}

nav_status_t nav_node_tick(nav_node_t *self, nav_can_frame_t out[NAV_NODE_MAX_TX],
                           uint32_t *n_out)
{
    int drive = 0;
    uint32_t n = 0u;
    struct nav_can_nav_pose_t pose;
    struct nav_can_nav_status_t status;
    if (self == NULL || out == NULL || n_out == NULL) {
        return NAV_E_ARG;
    }
    if (self->ready != 1u) {
        return NAV_E_NOT_READY;
    }
    update_feedback_health(self);
    self->frame_end = 0u;
    if (self->mode == NAV_MODE_RUN || self->mode == NAV_MODE_FEEDBACK_LOST ||
        self->mode == NAV_MODE_DRIVE_FAULT) {
        /* integrate all travel reported so far: nothing is lost with a dropped frame */
        nav_real_t dl = (nav_real_t)travel_raw(self->pos_raw[0], self->used_raw[0]) * self->pos_scale;
        nav_real_t dr = (nav_real_t)travel_raw(self->pos_raw[1], self->used_raw[1]) * self->pos_scale;
        nav_wheel_cmd_t cmd;
        nav_status_t st = nav_runtime_step(&self->rt, dl, dr, self->obs_ready, self->n_obs_ready, &cmd);
        self->used_raw[0] = self->pos_raw[0];
        self->used_raw[1] = self->pos_raw[1];
        if (st == NAV_OK) {
            self->cmd = cmd;
            drive = self->mode == NAV_MODE_RUN;
#if NAV_CIA402
            if (self->p.motor_profile == NAV_MOTOR_CIA402) {
                drive = drive && nav_cia402_enabled(&self->cia, 0u) != 0 &&
                        nav_cia402_enabled(&self->cia, 1u) != 0;
            }
#endif
        } else {
            self->counters.runtime_refused++;
        }
    }
    self->n_obs_ready = 0u;
    if (!drive) {
        self->cmd.v = self->cmd.omega = self->cmd.v_left = self->cmd.v_right = NAV_R(0.0);
    }
#if NAV_CIA402
    if (self->p.motor_profile == NAV_MOTOR_CIA402) {
        const nav_real_t speed[2] = {self->cmd.v_left, self->cmd.v_right};
        int run = self->mode != NAV_MODE_REFUSED;
        int stuck = 0;
        (void)nav_cia402_tick(&self->cia, speed, run, out, &n);
        stuck = nav_cia402_stuck(&self->cia, 0u) != 0 || nav_cia402_stuck(&self->cia, 1u) != 0;
        if (stuck && self->mode == NAV_MODE_RUN) {
            self->mode = NAV_MODE_DRIVE_FAULT; /* reported, and zero until both are enabled */
            self->counters.drive_faults++;
        } else if (!stuck && self->mode == NAV_MODE_DRIVE_FAULT) {
            self->mode = NAV_MODE_RUN;
        }
    } else
#endif
    {
        pack_command(self, 0u, self->cmd.v_left, drive, &out[0]);
        pack_command(self, 1u, self->cmd.v_right, drive, &out[1]);
        n = 2u;
    }

    (void)nav_can_nav_pose_init(&pose);
    if (self->mode == NAV_MODE_RUN || self->mode == NAV_MODE_FEEDBACK_LOST ||
        self->mode == NAV_MODE_DRIVE_FAULT) {
        float x = (float)self->rt.ukf.x[0], y = (float)self->rt.ukf.x[1];
        float th = (float)self->rt.ukf.x[2], h = (float)self->rt.h;
        pose.x = nav_can_nav_pose_x_is_in_phys_range(x) ? nav_can_nav_pose_x_encode(x) : 0;
        pose.y = nav_can_nav_pose_y_is_in_phys_range(y) ? nav_can_nav_pose_y_encode(y) : 0;
        pose.theta = nav_can_nav_pose_theta_is_in_phys_range(th) ? nav_can_nav_pose_theta_encode(th) : 0;
        pose.entropy = nav_can_nav_pose_entropy_is_in_phys_range(h) ? nav_can_nav_pose_entropy_encode(h) : 0;
    }
    out[n].id = NAV_CAN_NAV_POSE_FRAME_ID;
    out[n].len = NAV_CAN_NAV_POSE_LENGTH;
    (void)nav_can_nav_pose_pack(out[n].data, &pose, sizeof(out[n].data));
    n++;

    (void)nav_can_nav_status_init(&status);
    status.mode = (uint8_t)self->mode;
    status.goal_index = (uint8_t)(self->rt.goal_index & 0x0Fu);
    status.v_target = v_target_raw(drive ? (float)self->rt.v_target : 0.0f);
    status.rx_crc_errors = sat8(self->counters.bad_crc);
    status.rx_seq_errors = sat8(self->counters.repeated + self->counters.wrong_seq);
    status.rx_rejected = sat8(self->counters.unknown_id + self->counters.wrong_length +
                              self->counters.out_of_range);
    status.obs_frames_dropped = sat8(self->counters.obs_frames_dropped);
    status.feedback_faults = sat8(self->counters.feedback_faults);
    status.tick = (uint8_t)(self->sync_tick & 0xFFu);
    out[n].id = NAV_CAN_NAV_STATUS_FRAME_ID;
    out[n].len = NAV_CAN_NAV_STATUS_LENGTH;
    (void)nav_can_nav_status_pack(out[n].data, &status, sizeof(out[n].data));
    n++;
    *n_out = n;
    return NAV_OK;
}
