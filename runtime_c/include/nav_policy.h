/// The compressed velocity policy: nearest cluster mean in the normalized state -> v_target.
///
/// The policy is data, bound at run time: a descriptor (nav_policy_data_t) points at the arrays
/// `blurnav compress` generates (a header of `static const` arrays and one descriptor, see
/// trainer/cgen.py) or that a host tool filled from a cluster file. One program holds any number
/// of policies; nav_policy_init() binds one after checking the descriptor's version, its counts
/// against its arrays' lengths (before reading them), the CRC-32 of the data and every number in
/// them; lookups then work in float over constant memory.
///
/// The state: d (m, to the current waypoint, eq. 7), phi (rad, eq. 8), h (nats, eq. 9; with
/// NAV_POLICY_F_ROOM the caller passes h - ln(room / 1 m), the leg's room from the mission) and,
/// with NAV_POLICY_F_LAST, whether the current waypoint is the destination. Each of d, phi, h is
/// clamped to the range it was learned over ([lo, hi]) before it is normalized, so a state beyond
/// that range reads the policy at the range's edge, never an extrapolation.
#ifndef NAV_POLICY_H
#define NAV_POLICY_H

#include <stdint.h>

#include "nav_status.h"

#ifdef __cplusplus
extern "C" {
#endif

/// The format version of policy data this runtime reads (4: features flags and learned ranges).
#define NAV_POLICY_EXPECTED_VERSION 4u

/// 2 pi as a float: phi's period in radians. The lookup measures the heading difference to a
/// mean the shorter way round, over the period NAV_POLICY_TWO_PI * scale[1] in normalized units.
#define NAV_POLICY_TWO_PI 6.28318531f

/// The largest cluster count a descriptor may declare.
#define NAV_POLICY_MAX_CLUSTERS 64u

/// The largest velocity (m/s) a descriptor may hold: above any wheeled indoor robot's top speed.
#define NAV_POLICY_MAX_VELOCITY 10.0f

/// Feature flags (nav_policy_data_t.features).
/// NAV_POLICY_F_LAST: clusters [0, last_count) serve the leg to the destination, clusters
/// [last_count, count) the legs to the waypoints before it.
#define NAV_POLICY_F_LAST 1u
/// NAV_POLICY_F_ROOM: h is measured against the leg's room, h - ln(room / 1 m) (the runtime
/// needs each leg's room, nav_runtime_init's `rooms`).
#define NAV_POLICY_F_ROOM 2u
/// Every flag this runtime knows; a descriptor with another bit set is refused.
#define NAV_POLICY_F_KNOWN (NAV_POLICY_F_LAST | NAV_POLICY_F_ROOM)

/// Policy data as the generator (or a host loader) lays them out. Not copied: the arrays must
/// outlive every nav_policy_t bound to them.
typedef struct nav_policy_data {
    uint32_t version;      ///< NAV_POLICY_EXPECTED_VERSION
    uint32_t features;     ///< NAV_POLICY_F_* flags
    uint32_t count;        ///< clusters, 1..NAV_POLICY_MAX_CLUSTERS (2.. with NAV_POLICY_F_LAST)
    uint32_t last_count;   ///< NAV_POLICY_F_LAST: 1..count-1; without it: count
    const float *lo;       ///< [3] lowest d, phi, h learned over: inputs are clamped to [lo, hi]
    const float *hi;       ///< [3] highest; lo < hi
    const float *offset;   ///< [3] normalized = (clamp(x) - offset) * scale, for d, phi, h
    const float *scale;    ///< [3] > 0
    const float *means;    ///< [means_len] = [count][3], normalized
    const float *velocity; ///< [velocity_len] = [count], m/s in (0, NAV_POLICY_MAX_VELOCITY]
    uint32_t means_len;    ///< floats in means (sizeof-derived in a generated header)
    uint32_t velocity_len; ///< floats in velocity
    uint32_t crc32;        ///< nav_policy_data_crc() of the fields above
} nav_policy_data_t;

/// Caller-owned state. Fields are read-only for the caller.
typedef struct nav_policy {
    const float *lo;       ///< [3] of the bound data
    const float *hi;       ///< [3]
    const float *offset;   ///< [3]
    const float *scale;    ///< [3]
    const float *means;    ///< [count][3]
    const float *velocity; ///< [count]
    uint32_t features;     ///< NAV_POLICY_F_* of the bound data
    uint32_t count;        ///< number of clusters
    uint32_t last_count;   ///< clusters of the destination's leg (count without NAV_POLICY_F_LAST)
    uint32_t ready;        ///< 1 after a successful init
    uint32_t rejected;     ///< lookups refused for a non-finite input (fault counter)
} nav_policy_t;

/// Check `data` and bind it. Preconditions: none (every pointer is checked). Checks, in order:
/// pointers non-NULL (NAV_E_ARG), version (NAV_E_VERSION), features known, count in
/// 1..NAV_POLICY_MAX_CLUSTERS, last_count as the flags say, means_len == 3 * count and
/// velocity_len == count (NAV_E_RANGE; nothing of the arrays is read before these hold), the
/// CRC-32 (NAV_E_CRC), then every number: finite, lo < hi, scale > 0, velocities in
/// (0, NAV_POLICY_MAX_VELOCITY] (NAV_E_RANGE). Changes: *self only on NAV_OK (ready, the
/// pointers, rejected = 0); a refused descriptor leaves *self byte-identical.
/// Cost: one CRC over 4 * (16 + 4 * count) bytes and one pass over the numbers.
nav_status_t nav_policy_init(nav_policy_t *self, const nav_policy_data_t *data);

/// Check `data` as nav_policy_init does, binding nothing. Same statuses; changes nothing.
/// Pre: none. Changes: nothing. Cost: as nav_policy_init.
nav_status_t nav_policy_check(const nav_policy_data_t *data);

/// Target velocity (m/s) of the nearest cluster to (d m, phi rad, h nats), among those of the
/// destination's leg when `last` is non-zero and of the other legs when it is zero (with
/// NAV_POLICY_F_LAST; without it `last` is ignored); ties go to the lowest index. Each input is
/// first clamped to [lo, hi]. The heading difference is taken the shorter way round the circle
/// (phi = -pi and pi are one heading). Preconditions: none. Returns NAV_E_ARG (NULL),
/// NAV_E_NOT_READY, NAV_E_NONFINITE (counted in self->rejected, nothing else changed, *v_target
/// untouched) or NAV_OK (writes *v_target only). Cost: 3 * count multiply-adds and up to 2 * count
/// compares.
nav_status_t nav_policy_lookup(nav_policy_t *self, float d, float phi, float h, uint32_t last,
                               float *v_target);

/// CRC-32 of the policy data as the generator computes it: version, features, count,
/// last_count (uint32, LSB first), then lo, hi, offset, scale, means, velocity as IEEE-754 single
/// words, LSB first. Preconditions: the arrays hold 3, 3, 3, 3, 3 * count and count floats.
/// Changes nothing. Cost: 4 * (16 + 4 * count) bytes.
uint32_t nav_policy_data_crc(const nav_policy_data_t *data);

#ifdef __cplusplus
}
#endif

#endif /* NAV_POLICY_H */
