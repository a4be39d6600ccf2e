/// The controller node: nav_runtime behind the CAN protocol of protocol/blurnav.dbc. It sees
/// nothing but frames: wheel feedback, camera observations, the mission and SYNC in; wheel
/// commands and its status out. One control tick per sync window (nav_node_tick, called by the
/// node's timer at the end of the window that follows each SYNC). All memory caller-owned.
#ifndef NAV_NODE_H
#define NAV_NODE_H

#include <stdint.h>

#include "nav_can_frame.h"
#include "nav_cia402.h"
#include "nav_e2e.h"
#include "nav_runtime.h"

#ifdef __cplusplus
extern "C" {
#endif

/// Frames nav_node_tick emits at most: the motor profile's (blurnav: two commands; CiA 402: up
/// to NAV_CIA402_MAX_TX), then pose and status.
#define NAV_NODE_MAX_TX (NAV_CIA402_MAX_TX + 2u)

/// How the controller commands its wheels.
typedef enum nav_motor_profile {
    NAV_MOTOR_BLURNAV = 0, ///< MOTOR_CMD_x / WHEEL_FB_x of protocol/blurnav.dbc (E2E-protected)
    NAV_MOTOR_CIA402 = 1   ///< CANopen CiA 402 drives in profile velocity mode (nav_cia402.h)
} nav_motor_profile_t;

/// Operating mode, as sent in NAV_STATUS.Mode.
typedef enum nav_node_mode {
    NAV_MODE_WAIT_MISSION = 0, ///< no complete mission yet: commands zero, disabled
    NAV_MODE_RUN = 1,          ///< driving
    NAV_MODE_FEEDBACK_LOST = 2,///< wheel feedback missing: commands zero until it returns
    NAV_MODE_REFUSED = 3,      ///< the policy data failed their check: never drives
    NAV_MODE_DRIVE_FAULT = 4   ///< CiA 402: a drive not enabled in enable_timeout_ticks: zero
} nav_node_mode_t;

typedef struct nav_node_params {
    nav_runtime_params_t runtime;
    nav_real_t P0[9];                  ///< initial pose covariance (the mission gives the mean)
    uint8_t max_delta_counter;         ///< E2E: accepted alive-counter step, 1..14
    uint32_t feedback_timeout_ticks;   ///< ticks without fresh feedback of a wheel -> fault
    uint32_t feedback_recover_ticks;   ///< ticks of fresh feedback of both wheels to re-enable
    nav_motor_profile_t motor_profile; ///< how the wheels are commanded
    nav_cia402_params_t cia402;        ///< the drives, when motor_profile is NAV_MOTOR_CIA402
} nav_node_params_t;

/// Fault counters, each incremented once per refused frame or event.
typedef struct nav_node_counters {
    uint32_t rx_frames;         ///< every frame passed to nav_node_rx
    uint32_t unknown_id;
    uint32_t wrong_length;
    uint32_t bad_crc;
    uint32_t repeated;          ///< E2E counter repeated (a repeat or a replay)
    uint32_t wrong_seq;         ///< E2E counter jumped beyond max_delta_counter
    uint32_t out_of_range;      ///< a signal outside its DBC range
    uint32_t obs_frames_dropped;///< camera frames not received whole
    uint32_t feedback_faults;   ///< entries into NAV_MODE_FEEDBACK_LOST
    uint32_t runtime_refused;   ///< ticks whose sensor data nav_runtime_step refused
    uint32_t late_frames;       ///< feedback not of the last SYNC's Tick: refused, not fresh
    uint32_t drive_faults;      ///< entries into NAV_MODE_DRIVE_FAULT
} nav_node_counters_t;

typedef struct nav_node {
    nav_runtime_t rt;
    nav_node_params_t p;
    nav_node_mode_t mode;
    nav_status_t policy_status; ///< the start-up check of the policy data
    /* mission */
    nav_real_t start[3];
    uint32_t have_start;
    nav_real_t wp[NAV_MAX_WAYPOINTS][2];
    nav_real_t wp_room[NAV_MAX_WAYPOINTS]; ///< m, the room beside the leg to each waypoint
    uint32_t wp_mask;           ///< bit i: waypoint i received
    uint32_t wp_last;           ///< index of the destination + 1; 0 while unknown
    /* wheels: 0 left, 1 right */
    nav_e2e_rx_t fb_rx[2];
    int32_t pos_raw[2];         ///< last reported rim position, DBC raw units (1e-5 m)
    int32_t used_raw[2];        ///< position already integrated by the filter
    uint32_t pos_valid[2];
    uint32_t fresh[2];          ///< fresh feedback since the last tick
    uint32_t missing_ticks;
    uint32_t recover_ticks;
    /* camera */
    nav_obs_t obs_buf[NAV_MAX_OBS];
    uint32_t obs_seq;           ///< Seq of the frame being collected, 16 = none
    uint32_t obs_mask;
    nav_obs_t obs_ready[NAV_MAX_OBS];
    uint32_t n_obs_ready;
    uint32_t frame_end;         ///< a CAM_FRAME_END arrived since the last SYNC
    /* out */
    nav_e2e_tx_t cmd_tx[2];
    uint32_t sync_tick;         ///< Tick of the last SYNC (CiA 402 profile: its 1-byte counter)
    uint32_t epoch;           ///< Epoch of the last SYNC: in every protected frame's data ID
    uint32_t synced;
    nav_wheel_cmd_t cmd;        ///< last command sent
    nav_real_t pos_scale;       ///< m of rim travel per unit of pos_raw
#if NAV_CIA402
    nav_cia402_t cia;           ///< the CiA 402 master (profile NAV_MOTOR_CIA402)
#endif
    nav_node_counters_t counters;
    uint32_t ready;
} nav_node_t;

/// Check the policy data (mode REFUSED if they fail) and reset everything; the node then waits
/// for MISSION_START and the waypoints. NAV_E_ARG (nothing changed) for a parameter out of its
/// range, including the CiA 402 parameters with that profile.
/// Pre: params->runtime.policy outlives the node. Changes: *self, except on NAV_E_ARG. Cost: the
/// policy's CRC check.
nav_status_t nav_node_init(nav_node_t *self, const nav_node_params_t *params);

/// Take one received frame (with the CiA 402 profile, the drives' frames go to nav_cia402_rx,
/// WHEEL_FB_x are unknown and SYNC is CiA 301's: no data or a 1-byte counter, longer refused). Returns NAV_OK when the frame was used; a refused frame returns
/// NAV_E_RANGE (unknown ID, wrong length, a signal out of range), NAV_E_CRC (bad CRC, or a
/// frame of another epoch), NAV_E_STALE (repeated or out-of-sequence counter, or feedback
/// whose Tick is not the last SYNC's) and increments its counter. Never changes the pose estimate:
/// that happens in nav_node_tick.
/// Pre: none (NULL gives NAV_E_ARG). Changes: the mission, link and feedback state the frame is
/// for, and counters. Cost: constant (one unpack, one CRC-8).
nav_status_t nav_node_rx(nav_node_t *self, const nav_can_frame_t *frame);

/// 1 once everything a running node takes each tick has come since the last SYNC: fresh feedback
/// of both wheels (with CiA 402, both drives' positions) and the camera's CAM_FRAME_END; else 0
/// (also while waiting for the mission or refused, so a window then lasts to its deadline). A
/// program may end the sync window here instead of waiting for its deadline.
/// Pre: none (NULL gives 0). Changes: nothing. Cost: constant.
int nav_node_window_complete(const nav_node_t *self);

/// End of the sync window: one runtime step on what arrived (or zero commands while waiting,
/// refused, without feedback, or, with CiA 402 drives, while a drive is not enabled), then the
/// frames to send in out[0..*n_out-1]: MOTOR_CMD_L, MOTOR_CMD_R (blurnav profile) or those of
/// nav_cia402_tick (CiA 402 profile), then NAV_POSE, NAV_STATUS.
/// Pre: out has NAV_NODE_MAX_TX frames. Changes: *self, out, *n_out. Cost: one nav_runtime_step
/// while running, else constant.
nav_status_t nav_node_tick(nav_node_t *self, nav_can_frame_t out[NAV_NODE_MAX_TX],
                           uint32_t *n_out);

#ifdef __cplusplus
}
#endif

#endif /* NAV_NODE_H */
