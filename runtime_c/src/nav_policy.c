#include "nav_policy.h"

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

uint32_t nav_policy_data_crc(uint32_t version, uint32_t count, const float *offset,
                             const float *scale, const float *means, const float *velocity)
{
    uint32_t crc = nav_crc32_u32(0u, version);
    crc = nav_crc32_u32(crc, count);
    crc = crc_floats(crc, offset, 3u);
    crc = crc_floats(crc, scale, 3u);
    crc = crc_floats(crc, means, 3u * (size_t)count);
    return crc_floats(crc, velocity, (size_t)count);
}

nav_status_t nav_policy_check(const nav_policy_data_t *data)
{
    if (data == NULL || data->offset == NULL || data->scale == NULL || data->means == NULL ||
        data->velocity == NULL) {
        return NAV_E_ARG;
    }
    if (data->version != NAV_POLICY_EXPECTED_VERSION) {
        return NAV_E_VERSION;
    }
    /* the lengths before any read of the arrays: a count that disagrees with them is refused */
    if (data->count < 1u || data->count > NAV_POLICY_MAX_CLUSTERS ||
        data->means_len != 3u * data->count || data->velocity_len != data->count) {
        return NAV_E_RANGE;
    }
    if (nav_policy_data_crc(data->version, data->count, data->offset, data->scale, data->means,
                            data->velocity) != data->crc32) {
        return NAV_E_CRC;
    }
    return NAV_OK;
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
    self->offset = data->offset;
    self->scale = data->scale;
    self->means = data->means;
    self->velocity = data->velocity;
    self->count = data->count;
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

nav_status_t nav_policy_lookup(nav_policy_t *self, float d, float phi, float h, float *v_target)
{
    float n[3];
    float period;
    float best = 0.0f;
    uint32_t j;
    uint32_t arg = 0u;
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
    n[0] = (d - self->offset[0]) * self->scale[0];
    n[1] = (phi - self->offset[1]) * self->scale[1];
    n[2] = (h - self->offset[2]) * self->scale[2];
    period = NAV_POLICY_TWO_PI * fabsf(self->scale[1]); /* 2 pi rad, normalized */
    for (j = 0u; j < self->count; ++j) {
        const float *m = &self->means[3u * j];
        const float e0 = n[0] - m[0];
        const float e1 = wrapped_size(n[1] - m[1], period);
        const float e2 = n[2] - m[2];
        /* dist^2 = (e0^2 + e1^2) + e2^2, in this order (the Python policy sums the same way) */
        const float dist = (e0 * e0 + e1 * e1) + e2 * e2;
        if (j == 0u || dist < best) {
            best = dist;
            arg = j;
        }
    }
    *v_target = self->velocity[arg];
    return NAV_OK;
}
