/// The CiA 402 motor-driver profile: the controller as CANopen master of two wheel drives in
/// profile velocity mode. It starts the drives (NMT), steps each through the CiA 402 state
/// machine to operation enabled (and back through a fault reset after a fault), sends the target
/// velocity in RPDO1 after each SYNC, reads statusword, velocity and position from TPDO1/TPDO2,
/// produces the controller's heartbeat and watches the drives' heartbeats and EMCY.
///
/// The PDO mapping is that of protocol/cia402_drive.eds (predefined connection set, node id n):
///   RPDO1 0x200+n, 7 bytes: controlword 0x6040 (u16), target velocity 0x60FF (i32), modes of
///         operation 0x6060 (i8, always 3: profile velocity)
///   TPDO1 0x180+n, 6 bytes: statusword 0x6041 (u16), velocity actual 0x606C (i32)
///   TPDO2 0x280+n, 5 bytes: position actual 0x6064 (i32), modes of operation display 0x6061
///   EMCY  0x080+n, 8 bytes; heartbeat 0x700+n, 1 byte; NMT 0x000, 2 bytes; SDO 0x600+n
///   (request), 0x580+n (response), 8 bytes.
/// Velocities are encoder increments per second, positions increments. All memory caller-owned.
///
/// Commissioning: before it starts a drive (NMT), the master writes the drive's object
/// dictionary entries of params.sdo[] one by one with expedited SDO downloads (CiA 301), one
/// request per tick and drive, each confirmed before the next; a drive that does not answer in
/// sdo_timeout_ticks is asked again, one that aborts a write is never started (until its next
/// boot-up message, which restarts commissioning from the first entry). A commissioned drive
/// whose heartbeat times out may have rebooted with its boot-up lost (its stored settings, and
/// so no heartbeat, again): the master sends it an NMT reset communication, which brings a
/// boot-up, and commissions it again from the first entry.
#ifndef NAV_CIA402_H
#define NAV_CIA402_H

#include <stdint.h>

#include "nav_can_frame.h"
#include "nav_real.h"
#include "nav_status.h"

#ifdef __cplusplus
extern "C" {
#endif

/// Build switch: 1 compiles the CiA 402 profile in (the default), 0 leaves it out (a firmware
/// for blurnav's own drives saves its flash, and nav_node_t its master's state, so every unit
/// that includes nav_node.h must see the same value; nav_node_init then refuses
/// NAV_MOTOR_CIA402).
#ifndef NAV_CIA402
#define NAV_CIA402 1
#endif
#if NAV_CIA402 != 0 && NAV_CIA402 != 1
#error "NAV_CIA402 must be 0 or 1"
#endif

/// frames nav_cia402_tick emits: NMT reset communication, SDO request or NMT start x2, RPDO1 x2,
/// heartbeat
#define NAV_CIA402_MAX_TX 5u

/// nav_cia402_sdo_t.size flag: the drive's node id is added to value (a COB-ID of the
/// predefined connection set, e.g. 0x180 + n).
#define NAV_CIA402_SDO_PLUS_NODE_ID 0x80u

/// One object dictionary entry written to each drive at commissioning.
typedef struct nav_cia402_sdo {
    uint16_t index;   ///< object index, e.g. 0x1A00
    uint8_t subindex; ///< sub-index
    uint8_t size;     ///< bytes: 1, 2 or 4; | NAV_CIA402_SDO_PLUS_NODE_ID
    uint32_t value;   ///< little-endian on the wire; must fit size
} nav_cia402_sdo_t;

/// CiA 402 states, as the statusword shows them.
typedef enum nav_cia402_state {
    NAV_CIA402_UNKNOWN = 0, ///< no statusword yet, or one that matches no state
    NAV_CIA402_NOT_READY = 1,
    NAV_CIA402_SWITCH_ON_DISABLED = 2,
    NAV_CIA402_READY = 3,
    NAV_CIA402_SWITCHED_ON = 4,
    NAV_CIA402_OPERATION_ENABLED = 5,
    NAV_CIA402_QUICK_STOP = 6,
    NAV_CIA402_FAULT_REACTION = 7,
    NAV_CIA402_FAULT = 8
} nav_cia402_state_t;

typedef struct nav_cia402_params {
    uint8_t node_id[2];           ///< left, right drive: 1..127, distinct
    uint8_t controller_id;        ///< own node id (heartbeat 0x700 + id): 1..127, not a drive's
    nav_real_t counts_per_m;      ///< encoder increments per metre of rim travel, finite, > 0
    int8_t polarity[2];           ///< +1, or -1 for a motor mounted mirrored
    uint32_t drive_timeout_ticks; ///< ticks without a drive's heartbeat before it is lost, >= 1
    uint32_t enable_timeout_ticks;///< ticks a drive may take to reach operation enabled, >= 1
    const nav_cia402_sdo_t *sdo;  ///< the entries written at commissioning (NULL when n_sdo 0)
    uint32_t n_sdo;               ///< their number, 0..255
    uint32_t sdo_timeout_ticks;   ///< ticks to wait for an SDO answer before asking again, >= 1
    int32_t following_tolerance;  ///< |velocity actual - command| allowed, increments/s, >= 0
    uint32_t following_ticks;     ///< ticks in a row beyond it that make a following error, >= 1
} nav_cia402_params_t;

/// What the master knows of one drive.
typedef struct nav_cia402_drive {
    uint8_t nmt;              ///< NMT state of its last heartbeat; 0xFF none (or it timed out)
    uint8_t hb_lost;          ///< 1 once its heartbeat timed out, until the next one
    uint16_t statusword;      ///< of the last TPDO1
    uint16_t controlword;     ///< last sent
    uint16_t emcy_code;       ///< last EMCY error code (0 = reset / none)
    uint32_t have_status;     ///< a TPDO1 arrived since it became operational
    uint32_t emcy_pending;    ///< an EMCY with an error code since the last tick
    uint32_t hb_age;          ///< ticks since its last heartbeat
    uint32_t fresh_position;  ///< a TPDO2 arrived since the last nav_cia402_take_position
    int32_t velocity;         ///< 0x606C, increments/s
    int32_t position;         ///< 0x6064, increments (wraps as INTEGER32)
    uint32_t waiting_ticks;   ///< ticks in a row it was asked to drive and was not enabled
                              ///< (a confirmed commissioning write starts the count anew)
    uint32_t stuck;           ///< 1 once waiting_ticks reached enable_timeout_ticks, until enabled
    uint32_t sdo_next;        ///< the next params.sdo[] entry to write; n_sdo when commissioned
    uint32_t sdo_wait;        ///< ticks since its request went out; 0 when none is outstanding
    uint32_t sdo_abort;       ///< the abort code of a refused write (commissioning stopped), else 0
    int32_t commanded;        ///< the target velocity of the last RPDO1, increments/s
    uint32_t follow;          ///< 1 when that RPDO1 went to an enabled drive (it is checked)
    uint32_t off_ticks;       ///< TPDO1s in a row whose velocity actual missed the command
    uint32_t not_following;   ///< 1 after a following error, until it is back in switch on disabled
    uint32_t reset_due;       ///< 1 when its heartbeat was lost once commissioned: an NMT reset
                              ///< communication goes to it in the next tick
} nav_cia402_drive_t;

/// Event counters, each incremented once per event.
typedef struct nav_cia402_counters {
    uint32_t emcy;           ///< EMCY frames carrying an error code
    uint32_t faults;         ///< entries of a drive into FAULT
    uint32_t fault_resets;   ///< fault-reset commands sent
    uint32_t nmt_starts;     ///< NMT start commands sent
    uint32_t heartbeat_lost; ///< drive heartbeats that timed out
    uint32_t wrong_length;   ///< drive frames of the wrong length (refused)
    uint32_t enable_timeouts;///< drives that did not reach operation enabled in time
    uint32_t sdo_writes;     ///< commissioning writes a drive confirmed
    uint32_t sdo_aborts;     ///< commissioning writes a drive refused
    uint32_t sdo_timeouts;   ///< SDO requests without an answer in sdo_timeout_ticks
    uint32_t following_errors;///< drives whose velocity actual did not follow the command
    uint32_t drive_resets;   ///< NMT reset communication sent to a commissioned drive gone silent
} nav_cia402_counters_t;

typedef struct nav_cia402 {
    nav_cia402_params_t p;
    nav_cia402_drive_t drive[2];
    nav_cia402_counters_t counters;
    uint32_t ready;
} nav_cia402_t;

/// Check params (NAV_E_ARG, nothing changed, if one is out of its range, or an sdo[] entry has
/// a size other than 1, 2 or 4 or a value that does not fit it) and reset the drives' state to
/// "nothing heard, not commissioned". Cost: O(n_sdo).
/// Pre: none (NULL and every parameter checked). Changes: *self only on NAV_OK. Cost: constant.
nav_status_t nav_cia402_init(nav_cia402_t *self, const nav_cia402_params_t *params);

/// 1 when `id` is one of the drives' frames this profile takes (TPDO1, TPDO2, EMCY, SDO
/// response, heartbeat),
/// else 0 (also for NULL or an uninitialized self). Changes nothing. Cost: constant.
/// Pre: none (NULL gives 0). Changes: nothing. Cost: constant.
int nav_cia402_owns(const nav_cia402_t *self, uint32_t id);

/// Take one frame of a drive. NAV_OK when used; NAV_E_RANGE for an id it does not own (nothing
/// changed) or a frame of the wrong length (only counters.wrong_length changes). Cost: constant.
/// Pre: none (NULL gives NAV_E_ARG). Changes: the owning drive's state and counters. Cost:
/// constant.
nav_status_t nav_cia402_rx(nav_cia402_t *self, const nav_can_frame_t *frame);

/// The CiA 402 state of a statusword. Pure, constant cost.
/// Pre: none. Changes: nothing. Cost: constant.
nav_cia402_state_t nav_cia402_state_of(uint16_t statusword);

/// 1 when drive `wheel` (0 left, 1 right) drives: commissioned, operational, operation enabled,
/// its heartbeat current, no EMCY since the last tick and no following error; else 0.
/// Pre: none (NULL, not ready or wheel > 1 give 0). Changes: nothing. Cost: constant.
int nav_cia402_enabled(const nav_cia402_t *self, uint32_t wheel);

/// 1 when drive `wheel` has been asked to drive for enable_timeout_ticks ticks in a row without
/// being enabled (not commissioned, stuck in a state short of operation enabled, silent, or
/// recovering from a following error), until it is enabled; else 0. Cost: constant.
/// Pre: none (NULL, not ready or wheel > 1 give 0). Changes: nothing. Cost: constant.
int nav_cia402_stuck(const nav_cia402_t *self, uint32_t wheel);

/// If a TPDO2 of drive `wheel` arrived since the last call, write its position in the
/// controller's sense (polarity applied, wrapping as INTEGER32) to *position, clear the flag
/// and return 1; else return 0 and change nothing. Cost: constant.
/// Pre: none (NULL, not ready or wheel > 1 give 0). Changes: *position and the flag, on 1 only.
/// Cost: constant.
int nav_cia402_take_position(nav_cia402_t *self, uint32_t wheel, int32_t *position);

/// End of the sync window: the frames for this tick in out[0..*n_out-1] — for each drive whose
/// heartbeat timed out once commissioned an NMT reset communication (once), else for each drive not
/// yet commissioned its next SDO request (when none is outstanding or the last timed out), for each
/// commissioned drive not operational an NMT start; RPDO1 for each drive (the controlword of its
/// next state-machine step towards operation enabled, or towards switch-on-disabled when `run` is
/// 0; a fault reset after a fault) with the target velocity speed[i] (m/s at the rim) where `run`
/// is nonzero and the drive is enabled, else 0; then the controller heartbeat. A speed that is not
/// finite or does not fit INTEGER32 increments is sent as 0. Ages the heartbeats and clears the
/// EMCY flags; counts, while `run`, the ticks each drive is not enabled (nav_cia402_stuck). A drive
/// commanded while enabled whose velocity actual (the next TPDO1, taken by nav_cia402_rx) differs
/// from that target by more than following_tolerance for following_ticks ticks in a row has a
/// following error: from that sync window it is not enabled (the node then zeroes both wheels) and
/// it is stepped down to switch on disabled, then up again.
/// NAV_E_ARG for NULL pointers (nothing changed). Cost: constant.
/// Pre: out has NAV_CIA402_MAX_TX frames. Changes: *self, out, *n_out. Cost: constant.
nav_status_t nav_cia402_tick(nav_cia402_t *self, const nav_real_t speed[2], int run,
                             nav_can_frame_t out[NAV_CIA402_MAX_TX], uint32_t *n_out);

#ifdef __cplusplus
}
#endif

#endif /* NAV_CIA402_H */
