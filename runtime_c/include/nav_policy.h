/// The compressed velocity policy: nearest cluster mean in normalized (d, phi, h) -> v_target.
///
/// The policy is data, bound at run time: a descriptor (nav_policy_data_t) points at the arrays
/// `blurnav compress` generates (a header of `static const` arrays and one descriptor, see
/// trainer/cgen.py) or that a host tool filled from a cluster file. One program holds any number
/// of policies; nav_policy_init() binds one after checking the descriptor's version, its counts
/// against its arrays' lengths (before reading them) and the CRC-32 of the data; lookups then work
/// in float over constant memory.
#ifndef NAV_POLICY_H
#define NAV_POLICY_H

#include <stdint.h>

#include "nav_status.h"

/// The format version of policy data this runtime reads (3: phi is measured around the circle).
#define NAV_POLICY_EXPECTED_VERSION 3u

/// 2 pi as a float: phi's period in radians. The lookup measures the heading difference to a
/// mean the shorter way round, over the period NAV_POLICY_TWO_PI * |scale[1]| in normalized units.
#define NAV_POLICY_TWO_PI 6.28318531f

/// The largest cluster count a descriptor may declare.
#define NAV_POLICY_MAX_CLUSTERS 64u

/// Policy data as the generator (or a host loader) lays them out. Not copied: the arrays must
/// outlive every nav_policy_t bound to them.
typedef struct nav_policy_data {
    uint32_t version;      ///< NAV_POLICY_EXPECTED_VERSION
    uint32_t count;        ///< clusters, 1..NAV_POLICY_MAX_CLUSTERS
    const float *offset;   ///< [3] normalized = (x - offset) * scale, for d, phi, h
    const float *scale;    ///< [3]
    const float *means;    ///< [means_len] = [count][3], normalized
    const float *velocity; ///< [velocity_len] = [count], m/s
    uint32_t means_len;    ///< floats in means (sizeof-derived in a generated header)
    uint32_t velocity_len; ///< floats in velocity
    uint32_t crc32;        ///< nav_policy_data_crc() of the fields above
} nav_policy_data_t;

/// Caller-owned state. Fields are read-only for the caller.
typedef struct nav_policy {
    const float *offset;   ///< [3] of the bound data
    const float *scale;    ///< [3]
    const float *means;    ///< [count][3]
    const float *velocity; ///< [count]
    uint32_t count;        ///< number of clusters
    uint32_t ready;        ///< 1 after a successful init
    uint32_t rejected;     ///< lookups refused for a non-finite input (fault counter)
} nav_policy_t;

/// Check `data` and bind it. Preconditions: none (every pointer is checked). Checks, in order:
/// pointers non-NULL (NAV_E_ARG), version (NAV_E_VERSION), count in 1..NAV_POLICY_MAX_CLUSTERS
/// and means_len == 3 * count and velocity_len == count (NAV_E_RANGE; nothing of the arrays is
/// read before these hold), the CRC-32 (NAV_E_CRC). Changes: *self only on NAV_OK (ready, the
/// pointers, rejected = 0); a refused descriptor leaves *self byte-identical.
/// Cost: one CRC over 4 * (8 + 4 * count) bytes.
nav_status_t nav_policy_init(nav_policy_t *self, const nav_policy_data_t *data);

/// Check `data` as nav_policy_init does, binding nothing. Same statuses; changes nothing.
/// Pre: none. Changes: nothing. Cost: one CRC over 4 * (8 + 4 * count) bytes.
nav_status_t nav_policy_check(const nav_policy_data_t *data);

/// Target velocity (m/s) of the cluster nearest to (d m, phi rad, h nats); ties go to the
/// lowest index. The heading difference is taken the shorter way round the circle (phi = -pi and
/// pi are one heading), exactly for phi in [-pi, pi] and means in phi's range. Preconditions: none. Returns NAV_E_ARG (NULL), NAV_E_NOT_READY, NAV_E_NONFINITE
/// (counted in self->rejected, nothing else changed, *v_target untouched) or NAV_OK (writes
/// *v_target only). Cost: 3 * count multiply-adds and up to 2 * count compares.
nav_status_t nav_policy_lookup(nav_policy_t *self, float d, float phi, float h, float *v_target);

/// CRC-32 of the policy data as the generator computes it: version, count (uint32, LSB first),
/// then offset, scale, means, velocity as IEEE-754 single words, LSB first. Preconditions: the
/// arrays hold 3, 3, 3 * count and count floats. Changes nothing. Cost: 4 * (8 + 4 * count) bytes.
uint32_t nav_policy_data_crc(uint32_t version, uint32_t count, const float *offset,
                             const float *scale, const float *means, const float *velocity);

#endif /* NAV_POLICY_H */
