#include "nav_ukf.h"

#include <stddef.h>
#include <string.h>

#define N NAV_UKF_N
#define NS NAV_UKF_SIGMAS
#define ZMAX NAV_UKF_ZMAX

static int all_finite(const nav_real_t *v, size_t n)
{
    size_t i;
    for (i = 0; i < n; ++i) {
        if (!isfinite(v[i])) {
            return 0;
        }
    }
    return 1;
}

/* Upper Cholesky factor U of the m x m matrix A (row-major, stride m), A = U^T U, reading only
 * the upper triangle of A, as LAPACK potrf('U') and scipy.linalg.cholesky do. Returns 0 when A
 * is not positive definite. U may be A (in place): each upper element of A is read just before
 * the same element of U is written, and the lower triangle of A is never read. */
static int cholesky_upper(const nav_real_t *A, nav_real_t *U, size_t m)
{
    size_t i, j, k;
    for (i = 1; i < m; ++i) {
        for (j = 0; j < i; ++j) {
            U[i * m + j] = NAV_R(0.0);
        }
    }
    for (j = 0; j < m; ++j) {
        nav_real_t s = A[j * m + j];
        for (k = 0; k < j; ++k) {
            s -= U[k * m + j] * U[k * m + j];
        }
        if (!(s > NAV_R(0.0))) {
            return 0;
        }
        U[j * m + j] = nav_sqrt(s);
        for (i = j + 1; i < m; ++i) {
            nav_real_t t = A[j * m + i];
            for (k = 0; k < j; ++k) {
                t -= U[k * m + j] * U[k * m + i];
            }
            U[j * m + i] = t / U[j * m + j];
        }
    }
    return 1;
}

/* Merwe scaled sigma points of (x, P) as OFFSETS from x: 0, +U[k], -U[k] with
 * U = chol((lambda + n) P), the heading offset wrapped. filterpy keeps absolute points x +- U[k];
 * offsets are the same filter, but in float they keep the precision that absolute world
 * coordinates (metres) lose against millimetre spreads. */
static int sigma_offsets_at(nav_real_t lambda, const nav_real_t *P, nav_real_t (*out)[N])
{
    nav_real_t A[N * N], U[N * N];
    size_t i, k;
    for (i = 0; i < N * N; ++i) {
        A[i] = (lambda + (nav_real_t)N) * P[i];
    }
    if (!cholesky_upper(A, U, N)) {
        return 0;
    }
    for (i = 0; i < N; ++i) {
        out[0][i] = NAV_R(0.0);
    }
    for (k = 0; k < N; ++k) {
        for (i = 0; i < N; ++i) {
            out[k + 1][i] = U[k * N + i];
            out[N + k + 1][i] = -U[k * N + i];
        }
        out[k + 1][2] = nav_wrap(out[k + 1][2]);
        out[N + k + 1][2] = nav_wrap(out[N + k + 1][2]);
    }
    return 1;
}

static int sigma_offsets(const nav_ukf_t *self, const nav_real_t *P, nav_real_t (*out)[N])
{
    return sigma_offsets_at(self->lambda, P, out);
}


static int positive_definite(const nav_real_t *P)
{
    nav_real_t U[N * N];
    return all_finite(P, N * N) && cholesky_upper(P, U, N);
}

/* The repair rule of nav_ukf.h: floor the variances, clamp the correlations. */
static void repair(nav_real_t *P)
{
    size_t i, j;
    const nav_real_t floor_v = (nav_real_t)NAV_VAR_FLOOR;
    for (i = 0; i < N; ++i) {
        if (!(P[i * N + i] >= floor_v)) {
            P[i * N + i] = floor_v;
        }
    }
    for (i = 0; i < N; ++i) {
        for (j = i + 1; j < N; ++j) {
            const nav_real_t lim = NAV_R(0.999) * nav_sqrt(P[i * N + i] * P[j * N + j]);
            nav_real_t c = P[i * N + j];
            c = c > lim ? lim : (c < -lim ? -lim : c);
            P[i * N + j] = c;
            P[j * N + i] = c;
        }
    }
}

/* What a step may change and an undo restores: the estimate and the prior sigma points. */
typedef struct saved {
    nav_real_t x[N], P[N * N], sigmas_f[NS][N];
    uint32_t last_fused;
} saved_t;

static void save(const nav_ukf_t *self, saved_t *s)
{
    (void)memcpy(s->x, self->x, sizeof(s->x));
    (void)memcpy(s->P, self->P, sizeof(s->P));
    (void)memcpy(s->sigmas_f, self->sigmas_f, sizeof(s->sigmas_f));
    s->last_fused = self->last_fused;
}

/* Undo a step: the estimate as it was before, the fault counters as they are now (they only
 * grow), the undo itself counted. */
static nav_status_t undo(nav_ukf_t *self, const saved_t *before)
{
    (void)memcpy(self->x, before->x, sizeof(self->x));
    (void)memcpy(self->P, before->P, sizeof(self->P));
    (void)memcpy(self->sigmas_f, before->sigmas_f, sizeof(self->sigmas_f));
    self->last_fused = before->last_fused;
    self->rejected_numeric++;
    return NAV_E_NUMERIC;
}

/* After a step: check the state; repair P or undo the step (see nav_ukf.h). */
static nav_status_t guard(nav_ukf_t *self, const saved_t *before)
{
    if (!all_finite(self->x, N) || !all_finite(self->P, N * N) ||
        !all_finite(&self->sigmas_f[0][0], NS * N)) {
        return undo(self, before);
    }
    if (!positive_definite(self->P)) {
        repair(self->P);
        self->repairs++;
        if (!positive_definite(self->P) || !sigma_offsets(self, self->P, self->sigmas_f)) {
            return undo(self, before);
        }
    }
    return NAV_OK;
}

static void symmetrize(nav_real_t *P)
{
    size_t i, j;
    for (i = 0; i < N; ++i) {
        for (j = i + 1; j < N; ++j) {
            const nav_real_t s = NAV_R(0.5) * (P[i * N + j] + P[j * N + i]);
            P[i * N + j] = s;
            P[j * N + i] = s;
        }
    }
}

/* A frame whose every landmark the gate refused (obs[idx[0..n-1]], nearest first). After
 * recover_frames of them in a row the estimate is taken to be wrong, not the landmarks: x
 * becomes the pose that maps the measured landmark positions (robot frame) onto their map
 * positions best in least squares (2D Procrustes), P = diag(recover_std^2). Fewer than two
 * landmarks or a degenerate frame: nothing, the next frame tries again. */
static void refused_frame(nav_ukf_t *self, const nav_obs_t *obs, const uint32_t *idx, uint32_t n)
{
    nav_real_t cpx = NAV_R(0.0), cpy = NAV_R(0.0), cmx = NAV_R(0.0), cmy = NAV_R(0.0);
    nav_real_t dot = NAV_R(0.0), cross = NAV_R(0.0), th, c, s, vxy, vth;
    uint32_t j;
    self->refused_frames++;
    if (self->p.recover_frames == 0u || self->refused_frames < self->p.recover_frames || n < 2u) {
        return;
    }
    for (j = 0; j < n; ++j) {
        const nav_obs_t *o = &obs[idx[j]];
        cpx += o->range * nav_cos(o->bearing);
        cpy += o->range * nav_sin(o->bearing);
        cmx += o->lx;
        cmy += o->ly;
    }
    cpx /= (nav_real_t)n;
    cpy /= (nav_real_t)n;
    cmx /= (nav_real_t)n;
    cmy /= (nav_real_t)n;
    for (j = 0; j < n; ++j) {
        const nav_obs_t *o = &obs[idx[j]];
        const nav_real_t ax = o->range * nav_cos(o->bearing) - cpx;
        const nav_real_t ay = o->range * nav_sin(o->bearing) - cpy;
        const nav_real_t bx = o->lx - cmx, by = o->ly - cmy;
        dot += ax * bx + ay * by;
        cross += ax * by - ay * bx;
    }
    if (!(dot * dot + cross * cross > NAV_R(1e-12))) {
        return;
    }
    th = nav_atan2(cross, dot);
    c = nav_cos(th);
    s = nav_sin(th);
    self->x[0] = cmx - (c * cpx - s * cpy);
    self->x[1] = cmy - (s * cpx + c * cpy);
    self->x[2] = nav_wrap(th);
    vxy = self->p.recover_std_xy * self->p.recover_std_xy;
    vth = self->p.recover_std_theta * self->p.recover_std_theta;
    for (j = 0; j < N * N; ++j) {
        self->P[j] = NAV_R(0.0);
    }
    self->P[0] = vxy;
    self->P[4] = vxy;
    self->P[8] = vth;
    self->refused_frames = 0u;
    self->recoveries++;
}

nav_status_t nav_ukf_init(nav_ukf_t *self, const nav_ukf_params_t *params,
                          const nav_real_t x0[NAV_UKF_N], const nav_real_t P0[NAV_UKF_N * NAV_UKF_N])
{
    size_t i;
    nav_real_t c, lambda, sig[NS][N];
    if (self == NULL || params == NULL || x0 == NULL || P0 == NULL) {
        return NAV_E_ARG;
    }
    /* every check before the first write: a refused init leaves *self as it was */
    if (!all_finite(x0, N) || !all_finite(P0, N * N) || !all_finite(&params->alpha, 1) ||
        !all_finite(&params->beta, 1) || !all_finite(&params->kappa, 1)) {
        return NAV_E_NONFINITE;
    }
    if (!(params->alpha > NAV_R(0.0)) || !(params->wheel_base > NAV_R(0.0)) ||
        !(params->range_std > NAV_R(0.0)) || !(params->bearing_std > NAV_R(0.0)) ||
        params->wheel_noise_rel < NAV_R(0.0) || params->wheel_noise_abs < NAV_R(0.0) ||
        params->yaw_noise_per_m < NAV_R(0.0) || !(params->gate_chi2 >= NAV_R(0.0)) ||
        params->max_observations < 1u ||
        params->max_observations > (uint32_t)NAV_MAX_OBS ||
        !(params->recover_std_xy >= NAV_R(0.0)) || !(params->recover_std_theta >= NAV_R(0.0))) {
        return NAV_E_ARG;
    }
    lambda = params->alpha * params->alpha * ((nav_real_t)N + params->kappa) - (nav_real_t)N;
    if (!(lambda + (nav_real_t)N > NAV_R(0.0)) || !sigma_offsets_at(lambda, P0, sig)) {
        return NAV_E_ARG; /* P0 not positive definite */
    }
    self->ready = 0u;
    self->last_fused = 0u;
    self->rejected_nonfinite = 0u;
    self->rejected_range = 0u;
    self->cholesky_failures = 0u;
    self->rejected_gate = 0u;
    self->repairs = 0u;
    self->rejected_numeric = 0u;
    self->refused_frames = 0u;
    self->recoveries = 0u;
    self->p = *params;
    self->lambda = lambda;
    /* Wm = Wc = 1 / (2 (n + lambda)); Wm0 = lambda / (n + lambda); Wc0 = Wm0 + 1 - alpha^2 + beta */
    c = NAV_R(0.5) / ((nav_real_t)N + self->lambda);
    for (i = 0; i < NS; ++i) {
        self->Wm[i] = c;
        self->Wc[i] = c;
    }
    self->Wm[0] = self->lambda / ((nav_real_t)N + self->lambda);
    self->Wc[0] = self->Wm[0] + NAV_R(1.0) - params->alpha * params->alpha + params->beta;
    for (i = 0; i < N; ++i) {
        self->x[i] = x0[i];
    }
    for (i = 0; i < N * N; ++i) {
        self->P[i] = P0[i];
    }
    (void)memcpy(self->sigmas_f, sig, sizeof(sig));
    self->ready = 1u;
    return NAV_OK;
}

nav_status_t nav_ukf_check_inputs(nav_ukf_t *self, nav_real_t d_left, nav_real_t d_right,
                                  const nav_obs_t *obs, uint32_t n)
{
    uint32_t i;
    int finite = isfinite(d_left) && isfinite(d_right), in_range = 1;
    for (i = 0; i < n && obs != NULL; ++i) {
        finite = finite && isfinite(obs[i].lx) && isfinite(obs[i].ly) &&
                 isfinite(obs[i].range) && isfinite(obs[i].bearing);
        in_range = in_range && nav_fabs(obs[i].lx) <= (nav_real_t)NAV_MAX_COORD &&
                   nav_fabs(obs[i].ly) <= (nav_real_t)NAV_MAX_COORD &&
                   obs[i].range >= NAV_R(0.0) && obs[i].range <= (nav_real_t)NAV_MAX_RANGE;
    }
    if (self == NULL || (obs == NULL && n > 0u)) {
        return NAV_E_ARG;
    }
    if (!finite) {
        self->rejected_nonfinite++;
        return NAV_E_NONFINITE;
    }
    if (!in_range || nav_fabs(d_left) > (nav_real_t)NAV_MAX_TRAVEL ||
        nav_fabs(d_right) > (nav_real_t)NAV_MAX_TRAVEL) {
        self->rejected_range++;
        return NAV_E_RANGE;
    }
    return NAV_OK;
}

/* One tick's odometry, midpoint rule: ds forward, dth turn, m = th + dth/2 and its cos, sin. */
typedef struct motion {
    nav_real_t ds, dth, m, c, s;
} motion_t;

static motion_t odometry_motion(const nav_ukf_t *self, nav_real_t d_left, nav_real_t d_right)
{
    motion_t mo;
    mo.ds = NAV_R(0.5) * (d_left + d_right);
    mo.dth = (d_right - d_left) / self->p.wheel_base;
    mo.m = self->x[2] + NAV_R(0.5) * mo.dth;
    mo.c = nav_cos(mo.m);
    mo.s = nav_sin(mo.m);
    return mo;
}

/* Step 1 of a predict: Q = J diag(var_l, var_r) J^T (+ the yaw random walk), J = d(x', y', th') /
 * d(dl, dr) at x. Cost: constant. */
static void process_noise(const nav_ukf_t *self, nav_real_t d_left, nav_real_t d_right,
                          const motion_t *mo, nav_real_t Q[N * N])
{
    const nav_real_t b = self->p.wheel_base;
    const nav_real_t k = mo->ds / (NAV_R(2.0) * b);
    nav_real_t J[N][2], var[2];
    size_t a, b2;
    var[0] = self->p.wheel_noise_rel * nav_fabs(d_left);
    var[0] = var[0] * var[0] + self->p.wheel_noise_abs * self->p.wheel_noise_abs;
    var[1] = self->p.wheel_noise_rel * nav_fabs(d_right);
    var[1] = var[1] * var[1] + self->p.wheel_noise_abs * self->p.wheel_noise_abs;
    J[0][0] = NAV_R(0.5) * mo->c + k * mo->s;
    J[0][1] = NAV_R(0.5) * mo->c - k * mo->s;
    J[1][0] = NAV_R(0.5) * mo->s - k * mo->c;
    J[1][1] = NAV_R(0.5) * mo->s + k * mo->c;
    J[2][0] = NAV_R(-1.0) / b;
    J[2][1] = NAV_R(1.0) / b;
    for (a = 0; a < N; ++a) {
        for (b2 = 0; b2 < N; ++b2) {
            Q[a * N + b2] = J[a][0] * var[0] * J[b2][0] + J[a][1] * var[1] * J[b2][1];
        }
    }
    Q[8] += self->p.yaw_noise_per_m * self->p.yaw_noise_per_m * nav_fabs(mo->ds);
}

/* Step 2: the motion of each sigma point x + o as an offset from the mean's motion:
 * e = (o_x + ds (cos(m + o_th) - cos m), o_y + ds (sin(m + o_th) - sin m), o_th), the differences
 * of cos and sin written as products, exact for small o_th. Cost: NS sin/cos pairs. */
static void propagate_sigmas(const motion_t *mo, const nav_real_t (*sig)[N], nav_real_t (*f)[N])
{
    size_t i;
    for (i = 0; i < NS; ++i) {
        const nav_real_t half = NAV_R(0.5) * sig[i][2];
        const nav_real_t sh = nav_sin(half);
        f[i][0] = sig[i][0] - NAV_R(2.0) * mo->ds * nav_sin(mo->m + half) * sh;
        f[i][1] = sig[i][1] + NAV_R(2.0) * mo->ds * nav_cos(mo->m + half) * sh;
        f[i][2] = sig[i][2];
    }
}

/* Step 3: the prior mean offset (weighted mean in x, y; circular mean of the headings) and
 * P = sum_i Wc_i r_i r_i^T + Q, r_i = e_i - mean offset, heading wrapped. Cost: NS N^2. */
static void prior_moments(const nav_ukf_t *self, const nav_real_t (*f)[N], const nav_real_t *Q,
                          nav_real_t x[N], nav_real_t P[N * N])
{
    nav_real_t ss = NAV_R(0.0), cs = NAV_R(0.0);
    size_t i, a, b2;
    x[0] = x[1] = NAV_R(0.0);
    for (i = 0; i < NS; ++i) {
        x[0] += self->Wm[i] * f[i][0];
        x[1] += self->Wm[i] * f[i][1];
        ss += self->Wm[i] * nav_sin(f[i][2]);
        cs += self->Wm[i] * nav_cos(f[i][2]);
    }
    x[2] = nav_atan2(ss, cs);
    for (a = 0; a < N * N; ++a) {
        P[a] = NAV_R(0.0);
    }
    for (i = 0; i < NS; ++i) {
        nav_real_t r[N];
        r[0] = f[i][0] - x[0];
        r[1] = f[i][1] - x[1];
        r[2] = nav_wrap(f[i][2] - x[2]);
        for (a = 0; a < N; ++a) {
            for (b2 = 0; b2 < N; ++b2) {
                P[a * N + b2] += self->Wc[i] * r[a] * r[b2];
            }
        }
    }
    for (a = 0; a < N * N; ++a) {
        P[a] += Q[a];
    }
}

nav_status_t nav_ukf_predict(nav_ukf_t *self, nav_real_t d_left, nav_real_t d_right)
{
    nav_real_t sig[NS][N], f[NS][N], x[N], P[N * N], Q[N * N];
    motion_t mo;
    nav_status_t st;
    saved_t before;
    size_t a;
    if (self == NULL) {
        return NAV_E_ARG;
    }
    if (self->ready != 1u) {
        return NAV_E_NOT_READY;
    }
    st = nav_ukf_check_inputs(self, d_left, d_right, NULL, 0u);
    if (st != NAV_OK) {
        return st;
    }
    save(self, &before);
    mo = odometry_motion(self, d_left, d_right);
    process_noise(self, d_left, d_right, &mo, Q);
    if (!sigma_offsets(self, self->P, sig)) {
        self->cholesky_failures++;
        return NAV_E_NUMERIC;
    }
    propagate_sigmas(&mo, (const nav_real_t(*)[N])sig, f);
    prior_moments(self, (const nav_real_t(*)[N])f, Q, x, P);
    /* the mean itself: the motion of x (x' = x + ds cos m, y' = y + ds sin m,
     * th' = wrap(th + dth)) plus the mean offset */
    x[0] += self->x[0] + mo.ds * mo.c;
    x[1] += self->x[1] + mo.ds * mo.s;
    x[2] = nav_wrap(nav_wrap(self->x[2] + mo.dth) + x[2]);
    /* the prior's sigma points, from P before symmetrization (as filterpy) */
    if (!all_finite(P, N * N) || !sigma_offsets(self, P, self->sigmas_f)) {
        self->cholesky_failures++;
        return undo(self, &before);
    }
    for (a = 0; a < N; ++a) {
        self->x[a] = x[a];
    }
    for (a = 0; a < N * N; ++a) {
        self->P[a] = P[a];
    }
    symmetrize(self->P);
    return guard(self, &before);
}

/* Step 1 of an update: the indices of the nearest max_observations observations by measured
 * range, ties in input order (a stable insertion sort); returns how many. Cost: n * max. */
static uint32_t select_nearest(const nav_ukf_t *self, const nav_obs_t *obs, uint32_t n,
                               uint32_t idx[NAV_MAX_OBS])
{
    uint32_t used = 0u, i;
    for (i = 0; i < n; ++i) {
        uint32_t pos = used;
        if (used == self->p.max_observations && !(obs[i].range < obs[idx[used - 1u]].range)) {
            continue;
        }
        while (pos > 0u && obs[i].range < obs[idx[pos - 1u]].range) {
            if (pos < self->p.max_observations) {
                idx[pos] = idx[pos - 1u];
            }
            pos--;
        }
        if (pos < self->p.max_observations) {
            idx[pos] = i;
        }
        if (used < self->p.max_observations) {
            used++;
        }
    }
    return used;
}

/* Step 2: z, the measured (range, bearing) of each selected landmark, and h, the measurement of
 * each from every sigma point x + o (the landmark taken relative to x first: small numbers).
 * Cost: NS * used hypot + atan2. */
static void measure_sigmas(nav_ukf_t *self, const nav_obs_t *obs, const uint32_t *idx,
                           uint32_t used, nav_real_t *z)
{
    nav_real_t(*h)[ZMAX] = self->work.h;
    uint32_t i, j;
    for (j = 0; j < used; ++j) {
        z[2u * j] = obs[idx[j]].range;
        z[2u * j + 1u] = obs[idx[j]].bearing;
    }
    for (i = 0; i < NS; ++i) {
        for (j = 0; j < used; ++j) {
            const nav_real_t ex = (obs[idx[j]].lx - self->x[0]) - self->sigmas_f[i][0];
            const nav_real_t ey = (obs[idx[j]].ly - self->x[1]) - self->sigmas_f[i][1];
            h[i][2u * j] = nav_hypot(ex, ey);
            h[i][2u * j + 1u] =
                nav_wrap(nav_atan2(ey, ex) - nav_wrap(self->x[2] + self->sigmas_f[i][2]));
        }
    }
}

/* Step 3: the predicted measurement zp, the weighted mean of the ranges and the circular mean
 * of the bearings. Cost: NS * zd sin/cos pairs. */
static void predict_measurement(const nav_ukf_t *self, size_t zd, nav_real_t *zp)
{
    const nav_real_t(*h)[ZMAX] = (const nav_real_t(*)[ZMAX])self->work.h;
    size_t a;
    uint32_t i;
    for (a = 0; a < zd; a += 2u) {
        nav_real_t m = NAV_R(0.0), ss = NAV_R(0.0), cs = NAV_R(0.0);
        for (i = 0; i < NS; ++i) {
            m += self->Wm[i] * h[i][a];
            ss += self->Wm[i] * nav_sin(h[i][a + 1u]);
            cs += self->Wm[i] * nav_cos(h[i][a + 1u]);
        }
        zp[a] = m;
        zp[a + 1u] = nav_atan2(ss, cs);
    }
}

/* Step 4: the chi^2 gate, landmark j alone: d2 = y_j^T S_j^-1 y_j with S_j its 2x2 block of S.
 * Kept landmarks are compacted to the front of h, zp, z (refused ones counted); returns how many
 * are kept. Cost: used * NS. */
static uint32_t gate(nav_ukf_t *self, uint32_t used, nav_real_t *zp, nav_real_t *z)
{
    nav_real_t(*h)[ZMAX] = self->work.h;
    uint32_t kept = 0u, i, j;
    for (j = 0; j < used; ++j) {
        const size_t r = 2u * (size_t)j;
        nav_real_t s00 = self->p.range_std * self->p.range_std, s01 = NAV_R(0.0);
        nav_real_t s11 = self->p.bearing_std * self->p.bearing_std, y0, y1, det, d2;
        for (i = 0; i < NS; ++i) {
            const nav_real_t e0 = h[i][r] - zp[r];
            const nav_real_t e1 = nav_wrap(h[i][r + 1u] - zp[r + 1u]);
            s00 += self->Wc[i] * e0 * e0;
            s01 += self->Wc[i] * e0 * e1;
            s11 += self->Wc[i] * e1 * e1;
        }
        y0 = z[r] - zp[r];
        y1 = nav_wrap(z[r + 1u] - zp[r + 1u]);
        det = s00 * s11 - s01 * s01;
        d2 = (s11 * y0 * y0 - NAV_R(2.0) * s01 * y0 * y1 + s00 * y1 * y1) / det;
        if (!(d2 <= self->p.gate_chi2)) {
            self->rejected_gate++;
            continue;
        }
        if (kept != j) { /* compact the kept landmark into slot `kept` */
            const size_t q = 2u * (size_t)kept;
            for (i = 0; i < NS; ++i) {
                h[i][q] = h[i][r];
                h[i][q + 1u] = h[i][r + 1u];
            }
            zp[q] = zp[r];
            zp[q + 1u] = zp[r + 1u];
            z[q] = z[r];
            z[q + 1u] = z[r + 1u];
        }
        kept++;
    }
    return kept;
}

/* Step 5: the innovation covariance S = sum Wc dz dz^T + R and the cross covariance
 * Pxz = sum Wc dx dz^T, into the work arrays. Cost: NS * (zd^2 + N zd). */
static void innovation_covariances(nav_ukf_t *self, size_t zd, const nav_real_t *zp)
{
    const nav_real_t(*h)[ZMAX] = (const nav_real_t(*)[ZMAX])self->work.h;
    nav_real_t *S = self->work.S, *Pxz = self->work.Pxz;
    nav_real_t dx[N];
    size_t a, b;
    uint32_t i;
    for (a = 0; a < zd * zd; ++a) {
        S[a] = NAV_R(0.0);
    }
    for (a = 0; a < N * zd; ++a) {
        Pxz[a] = NAV_R(0.0);
    }
    for (i = 0; i < NS; ++i) {
        nav_real_t dz[ZMAX];
        for (a = 0; a < zd; ++a) {
            dz[a] = h[i][a] - zp[a];
            if (a % 2u == 1u) {
                dz[a] = nav_wrap(dz[a]);
            }
        }
        for (a = 0; a < zd; ++a) {
            for (b = 0; b < zd; ++b) {
                S[a * zd + b] += self->Wc[i] * dz[a] * dz[b];
            }
        }
        dx[0] = self->sigmas_f[i][0];
        dx[1] = self->sigmas_f[i][1];
        dx[2] = self->sigmas_f[i][2];
        for (a = 0; a < N; ++a) {
            for (b = 0; b < zd; ++b) {
                Pxz[a * zd + b] += self->Wc[i] * dx[a] * dz[b];
            }
        }
    }
    for (a = 0; a < zd; a += 2u) {
        S[a * zd + a] += self->p.range_std * self->p.range_std;
        S[(a + 1u) * zd + a + 1u] += self->p.bearing_std * self->p.bearing_std;
    }
}

/* Step 6: the gain K = Pxz S^-1, solving S K^T = Pxz^T with S = U^T U (factored in place)
 * through W = Pxz U^-1; returns 0 if S is not positive definite. Cost: zd^3 / 6 + 2 N zd^2. */
static int kalman_gain(nav_ukf_t *self, size_t zd)
{
    const nav_real_t *Pxz = self->work.Pxz;
    nav_real_t *U = self->work.S, *K = self->work.K, *W = self->work.W;
    size_t a, b, c;
    if (!cholesky_upper(U, U, zd)) {
        return 0;
    }
    for (a = 0; a < N; ++a) {
        nav_real_t *w = &W[a * zd];
        for (b = 0; b < zd; ++b) { /* U^T w = Pxz[a] */
            nav_real_t t = Pxz[a * zd + b];
            for (c = 0; c < b; ++c) {
                t -= U[c * zd + b] * w[c];
            }
            w[b] = t / U[b * zd + b];
        }
        for (b = zd; b-- > 0u;) { /* U k = w */
            nav_real_t t = w[b];
            for (c = b + 1u; c < zd; ++c) {
                t -= U[b * zd + c] * K[a * zd + c];
            }
            K[a * zd + b] = t / U[b * zd + b];
        }
    }
    return 1;
}

/* Step 7: x = x (+) K y with y = residual(z, zp); P = P - K S K^T = P - W W^T (fewer roundings:
 * the float build loses less to the cancellation of a strong update). Cost: N^2 zd. */
static void correct(nav_ukf_t *self, size_t zd, const nav_real_t *z, const nav_real_t *zp)
{
    const nav_real_t *K = self->work.K, *W = self->work.W;
    nav_real_t y[ZMAX], dx[N];
    size_t a, b, c;
    for (a = 0; a < zd; ++a) {
        y[a] = z[a] - zp[a];
        if (a % 2u == 1u) {
            y[a] = nav_wrap(y[a]);
        }
    }
    for (a = 0; a < N; ++a) {
        nav_real_t t = NAV_R(0.0);
        for (b = 0; b < zd; ++b) {
            t += K[a * zd + b] * y[b];
        }
        dx[a] = t;
    }
    for (a = 0; a < N; ++a) {
        for (b = 0; b < N; ++b) {
            nav_real_t t = NAV_R(0.0);
            for (c = 0; c < zd; ++c) {
                t += W[a * zd + c] * W[b * zd + c];
            }
            self->P[a * N + b] -= t;
        }
    }
    self->x[0] += dx[0];
    self->x[1] += dx[1];
    self->x[2] = nav_wrap(self->x[2] + dx[2]);
    symmetrize(self->P);
}

nav_status_t nav_ukf_update(nav_ukf_t *self, const nav_obs_t *obs, uint32_t n)
{
    uint32_t idx[NAV_MAX_OBS];
    uint32_t used;
    nav_real_t zp[ZMAX], z[ZMAX];
    nav_status_t st;
    saved_t before;
    if (self == NULL || (obs == NULL && n > 0u)) {
        return NAV_E_ARG;
    }
    if (self->ready != 1u) {
        return NAV_E_NOT_READY;
    }
    st = nav_ukf_check_inputs(self, NAV_R(0.0), NAV_R(0.0), obs, n);
    if (st != NAV_OK) {
        return st;
    }
    self->last_fused = 0u;
    if (n == 0u) {
        return NAV_OK;
    }
    save(self, &before);
    used = select_nearest(self, obs, n, idx);
    measure_sigmas(self, obs, idx, used, z);
    predict_measurement(self, 2u * (size_t)used, zp);
    if (self->p.gate_chi2 > NAV_R(0.0)) {
        const uint32_t seen = used;
        used = gate(self, used, zp, z);
        if (used == 0u) {
            refused_frame(self, obs, idx, seen); /* nothing was compacted: idx is intact */
            return NAV_OK;
        }
        self->refused_frames = 0u;
    }
    innovation_covariances(self, 2u * (size_t)used, zp);
    if (!kalman_gain(self, 2u * (size_t)used)) {
        self->cholesky_failures++;
        self->rejected_numeric++;
        return NAV_E_NUMERIC;
    }
    correct(self, 2u * (size_t)used, z, zp);
    self->last_fused = used;
    /* the posterior's sigma points: update regenerates none (filterpy neither), but the guard
     * must see the new P factor */
    return guard(self, &before);
}

nav_status_t nav_ukf_entropy(const nav_ukf_t *self, nav_real_t *h)
{
    nav_real_t U[N * N], logdet = NAV_R(0.0);
    size_t i;
    if (self == NULL || h == NULL) {
        return NAV_E_ARG;
    }
    if (!cholesky_upper(self->P, U, N)) {
        return NAV_E_ARG;
    }
    for (i = 0; i < N; ++i) {
        logdet += NAV_R(2.0) * nav_log(U[i * N + i]);
    }
    /* eq. 9: h = 1/2 ln((2 pi e)^3 det P) */
    *h = NAV_R(0.5) * ((nav_real_t)N * nav_log(NAV_R(2.0) * NAV_PI * NAV_R(2.718281828459045)) + logdet);
    return NAV_OK;
}
