#include "nav_policy.h"

#include <float.h>
#include <math.h>
#include <stddef.h>
#include <string.h>

#include "nav_crc32.h"


static uint32_t crc_floats(uint32_t crc, const float *x, size_t n)
{
    size_t i;
    uint32_t w;
    for (i = 0; i < n; ++i) {
        memcpy(&w, &x[i], sizeof w);
        crc = nav_crc32_u32(crc, w);
    }
    return crc;
}

uint32_t nav_policy_data_crc(const nav_policy_data_t *data)
{
    const float *const arrays[6] = {data->lo,    data->hi,    data->offset,
                                    data->scale, data->means, data->velocity};
    const size_t lengths[6] = {3u, 3u, 3u, 3u, 3u * (size_t)data->count, (size_t)data->count};
    uint32_t crc = nav_crc32_u32(0u, data->version);
    size_t k;
    crc = nav_crc32_u32(crc, data->features);
    crc = nav_crc32_u32(crc, data->count);
    crc = nav_crc32_u32(crc, data->last_count);
    for (k = 0u; k < 6u; ++k) {
        crc = crc_floats(crc, arrays[k], lengths[k]);
    }
    return crc;
}

/* every number of CRC-valid data within what a lookup can work with: a CRC says the data arrived
   as written, not that what was written makes sense. Comparisons written so that NaN fails. */
static int numbers_sound(const nav_policy_data_t *data)
{
    uint32_t i;
    for (i = 0; i < 3u; ++i) {
        const float lo = data->lo[i], hi = data->hi[i], sc = data->scale[i];
        if (!(lo >= -FLT_MAX && hi <= FLT_MAX && lo < hi) || !(sc > 0.0f && sc <= FLT_MAX) ||
            !isfinite(data->offset[i])) {
            return 0;
        }
    }
    for (i = 0; i < 3u * data->count; ++i) {
        if (!isfinite(data->means[i])) {
            return 0;
        }
    }
    for (i = 0; i < data->count; ++i) {
        if (!(data->velocity[i] > 0.0f && data->velocity[i] <= NAV_POLICY_MAX_VELOCITY)) {
            return 0;
        }
    }
    return 1;
}

nav_status_t nav_policy_check(const nav_policy_data_t *data)
{
    uint32_t last_ok;
    if (data == NULL || data->lo == NULL || data->hi == NULL || data->offset == NULL ||
        data->scale == NULL || data->means == NULL || data->velocity == NULL) {
        return NAV_E_ARG;
    }
    if (data->version != NAV_POLICY_EXPECTED_VERSION) {
        return NAV_E_VERSION;
    }
    /* the counts before any read of the arrays: a count that disagrees with them is refused */
    if ((data->features & ~NAV_POLICY_F_KNOWN) != 0u || data->count < 1u ||
        data->count > NAV_POLICY_MAX_CLUSTERS || data->means_len != 3u * data->count ||
        data->velocity_len != data->count) {
        return NAV_E_RANGE;
    }
    last_ok = (data->features & NAV_POLICY_F_LAST) != 0u
                  ? (data->last_count >= 1u && data->last_count < data->count)
                  : (data->last_count == data->count);
    if (!last_ok) {
        return NAV_E_RANGE;
    }
    if (nav_policy_data_crc(data) != data->crc32) {
        return NAV_E_CRC;
    }
    return numbers_sound(data) ? NAV_OK : NAV_E_RANGE;
}

nav_status_t nav_policy_init(nav_policy_t *self, const nav_policy_data_t *data)
{
    nav_status_t st;
    if (self == NULL) {
        return NAV_E_ARG;
    }
    st = nav_policy_check(data);
    if (st != NAV_OK) {
        return st;
    }
    self->lo = data->lo;
    self->hi = data->hi;
    self->offset = data->offset;
    self->scale = data->scale;
    self->means = data->means;
    self->velocity = data->velocity;
    self->features = data->features;
    self->count = data->count;
    self->last_count = data->last_count;
    self->rejected = 0u;
    self->ready = 1u;
    return NAV_OK;
}

/* |e| measured the shorter way round a period p (> 0): phi is an angle, so -pi and pi are one
   heading, as in the learner's RBF grid. p - |e| is the size of e wrapped by one period, so the
   square is that of the wrapped difference. Exact for |e| <= 1.5 p: phi in [-pi, pi] and means
   in the phi range, as blurnav compress writes them. */
static float wrapped_size(float e, float p)
{
    const float a = fabsf(e);
    return a > 0.5f * p ? p - a : a;
}

/* x clamped to [lo, hi] (lo < hi, x finite) */
static float clamp(float x, float lo, float hi)
{
    return x < lo ? lo : (x > hi ? hi : x);
}

nav_status_t nav_policy_lookup(nav_policy_t *self, float d, float phi, float h, uint32_t last,
                               float *v_target)
{
    float n[3];
    float period;
    float best = 0.0f;
    uint32_t j, first, end;
    uint32_t arg;
    if (self == NULL || v_target == NULL) {
        return NAV_E_ARG;
    }
    if (self->ready != 1u) {
        return NAV_E_NOT_READY;
    }
    if (!isfinite(d) || !isfinite(phi) || !isfinite(h)) {
        self->rejected++;
        return NAV_E_NONFINITE;
    }
    n[0] = d;
    n[1] = phi;
    n[2] = h;
    for (j = 0u; j < 3u; ++j) {
        n[j] = (clamp(n[j], self->lo[j], self->hi[j]) - self->offset[j]) * self->scale[j];
    }
    period = NAV_POLICY_TWO_PI * self->scale[1]; /* 2 pi rad, normalized */
    first = 0u;
    end = self->count;
    if ((self->features & NAV_POLICY_F_LAST) != 0u) {
        if (last != 0u) {
            end = self->last_count;
        } else {
            first = self->last_count;
        }
    }
    arg = first;
    for (j = first; j < end; ++j) {
        const float *m = &self->means[3u * j];
        const float e0 = n[0] - m[0];
        const float e1 = wrapped_size(n[1] - m[1], period);
        const float e2 = n[2] - m[2];
        /* dist^2 = (e0^2 + e1^2) + e2^2, in this order (the Python policy sums the same way) */
        const float dist = (e0 * e0 + e1 * e1) + e2 * e2;
        if (j == first || dist < best) {
            best = dist;
            arg = j;
        }
    }
    *v_target = self->velocity[arg];
    return NAV_OK;
}
