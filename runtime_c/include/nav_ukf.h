/// Pose UKF on (x, y, theta): odometry predict, one stacked range-bearing update per camera
/// frame. The same algorithm, step for step, as runtime_py/ukf.py on filterpy (Merwe scaled
/// sigma points, circular means of theta and the bearings, wrapped residuals, P symmetrized).
/// No heap, no recursion; all memory is in the caller-owned nav_ukf_t.
#ifndef NAV_UKF_H
#define NAV_UKF_H

#include <stdint.h>

#include "nav_real.h"
#include "nav_status.h"

#ifdef __cplusplus
extern "C" {
#endif

/// Landmarks fused per camera frame, nearest first (runtime_py: filter.max_observations).
#ifndef NAV_MAX_OBS
#define NAV_MAX_OBS 8
#endif
#if NAV_MAX_OBS < 1 || NAV_MAX_OBS > 16
#error "NAV_MAX_OBS must be in 1..16"
#endif

/// Physical limits of the inputs; beyond them an input is refused (NAV_E_RANGE), since a finite
/// but absurd value (a 1e30 m wheel tick) would leave x and P finite and meaningless.
/// Each is set in integer units (the preprocessor checks only integers) and range-checked here.
#ifndef NAV_MAX_TRAVEL_MM
#define NAV_MAX_TRAVEL_MM 1000 ///< mm of wheel travel per tick (10 m/s at 10 Hz)
#endif
#if NAV_MAX_TRAVEL_MM < 1 || NAV_MAX_TRAVEL_MM > 100000
#error "NAV_MAX_TRAVEL_MM must be in 1..100000"
#endif
#ifndef NAV_MAX_COORD_M
#define NAV_MAX_COORD_M 100000 ///< m, |landmark map coordinate|
#endif
#if NAV_MAX_COORD_M < 1 || NAV_MAX_COORD_M > 10000000
#error "NAV_MAX_COORD_M must be in 1..10000000"
#endif
#ifndef NAV_MAX_RANGE_M
#define NAV_MAX_RANGE_M 100 ///< m, measured landmark range
#endif
#if NAV_MAX_RANGE_M < 1 || NAV_MAX_RANGE_M > 10000
#error "NAV_MAX_RANGE_M must be in 1..10000"
#endif
#define NAV_MAX_TRAVEL ((double)NAV_MAX_TRAVEL_MM / 1000.0) ///< m
#define NAV_MAX_COORD ((double)NAV_MAX_COORD_M)              ///< m
#define NAV_MAX_RANGE ((double)NAV_MAX_RANGE_M)              ///< m
/// Smallest variance a repaired covariance keeps (see the numerical health of nav_ukf_predict
/// and nav_ukf_update). A numerical constant of the filter, not a configuration macro.
#define NAV_VAR_FLOOR 1e-12

#define NAV_UKF_N 3                       ///< state dimension
#define NAV_UKF_SIGMAS (2 * NAV_UKF_N + 1) ///< sigma points
#define NAV_UKF_ZMAX (2 * NAV_MAX_OBS)     ///< largest stacked measurement

/// Filter parameters (the [filter] section of configs/blurnav.toml, plus the wheel base).
typedef struct nav_ukf_params {
    nav_real_t alpha, beta, kappa;            ///< Merwe scaled sigma points
    nav_real_t wheel_noise_rel;               ///< std of wheel travel per tick, relative
    nav_real_t wheel_noise_abs;               ///< additive std of wheel travel per tick, m
    nav_real_t yaw_noise_per_m;               ///< heading random walk, rad / sqrt(m)
    nav_real_t range_std, bearing_std;        ///< measurement noise, m and rad
    nav_real_t wheel_base;                    ///< m
    nav_real_t gate_chi2;                     ///< per-landmark Mahalanobis gate (2 dof); 0 = off
    uint32_t max_observations;                ///< 1..NAV_MAX_OBS
    uint32_t recover_frames;                  ///< frames in a row with every landmark gated out
                                              ///< before a re-localization; 0 = off
    nav_real_t recover_std_xy;                ///< std of x and y after a re-localization, m
    nav_real_t recover_std_theta;             ///< std of theta after a re-localization, rad
} nav_ukf_params_t;

/// One landmark observation: map position (m, world frame), range (m) and bearing (rad, robot
/// frame) measured from the wheel-axis centre.
typedef struct nav_obs {
    nav_real_t lx, ly, range, bearing;
} nav_obs_t;

/// Scratch memory of one stacked update, kept in the state so that the update needs little
/// stack (an MCU's stack is the scarcest memory); its contents mean nothing between calls.
typedef struct nav_ukf_work {
    nav_real_t h[NAV_UKF_SIGMAS][NAV_UKF_ZMAX]; ///< measurement sigma points
    nav_real_t S[NAV_UKF_ZMAX * NAV_UKF_ZMAX];  ///< innovation covariance, then its Cholesky factor
    nav_real_t Pxz[NAV_UKF_N * NAV_UKF_ZMAX];   ///< cross covariance
    nav_real_t K[NAV_UKF_N * NAV_UKF_ZMAX];     ///< gain
    nav_real_t W[NAV_UKF_N * NAV_UKF_ZMAX];     ///< Pxz U^-1
} nav_ukf_work_t;

/// Caller-owned filter state. x and P are the estimate; the rest is working memory and counters.
typedef struct nav_ukf {
    nav_real_t x[NAV_UKF_N];              ///< x (m), y (m), theta (rad, wrapped to [-pi, pi))
    nav_real_t P[NAV_UKF_N * NAV_UKF_N];  ///< covariance, row-major
    nav_ukf_params_t p;
    nav_real_t lambda;                    ///< alpha^2 (n + kappa) - n
    nav_real_t Wm[NAV_UKF_SIGMAS], Wc[NAV_UKF_SIGMAS];
    nav_real_t sigmas_f[NAV_UKF_SIGMAS][NAV_UKF_N]; ///< prior sigma points, as offsets from x
    uint32_t ready;                       ///< 1 after a successful init
    uint32_t last_fused;                  ///< landmarks fused by the last update
    uint32_t rejected_nonfinite;          ///< inputs refused for NaN/Inf (fault counter)
    uint32_t rejected_range;              ///< inputs refused beyond the NAV_MAX_ limits
    uint32_t cholesky_failures;           ///< factorizations that failed (fault counter)
    uint32_t rejected_gate;               ///< landmarks refused by the gate (fault counter)
    uint32_t repairs;                     ///< covariances repaired (fault counter)
    uint32_t rejected_numeric;            ///< steps undone for a non-finite result (fault counter)
    uint32_t refused_frames;              ///< frames in a row, so far, with every landmark gated out
    uint32_t recoveries;                  ///< re-localizations (fault counter)
    nav_ukf_work_t work;                  ///< scratch of nav_ukf_update
} nav_ukf_t;

/// Initialize with parameters and the initial belief (x0, P0 row-major). Checks every argument.
/// Returns NAV_OK, NAV_E_ARG or NAV_E_NONFINITE. Cost: one sigma-point generation.
/// Pre: none (NULL and every value checked). Changes: *self on NAV_OK only.
nav_status_t nav_ukf_init(nav_ukf_t *self, const nav_ukf_params_t *params,
                          const nav_real_t x0[NAV_UKF_N], const nav_real_t P0[NAV_UKF_N * NAV_UKF_N]);

/// Whether one tick's inputs are taken: NAV_E_ARG for a NULL self, or a NULL obs with n > 0;
/// NAV_E_NONFINITE for a non-finite value anywhere; NAV_E_RANGE for travel beyond
/// NAV_MAX_TRAVEL, a map coordinate beyond NAV_MAX_COORD or a range outside [0, NAV_MAX_RANGE];
/// else NAV_OK. A refusal changes one thing, its fault counter (rejected_nonfinite or
/// rejected_range); nothing else is read or written. nav_ukf_predict and nav_ukf_update refuse
/// exactly these (the observation checks with zero travel). Cost: O(n).
/// Pre: obs holds n observations (NULL only with 0).
nav_status_t nav_ukf_check_inputs(nav_ukf_t *self, nav_real_t d_left, nav_real_t d_right,
                                  const nav_obs_t *obs, uint32_t n);

/// Numerical health, after every predict and update (as PX4's estimator guards its covariance):
/// P is symmetrized; if x or P is not finite the step is undone (state restored), counted in
/// rejected_numeric and NAV_E_NUMERIC returned; if P is finite but not positive definite it is
/// repaired (variances floored at NAV_VAR_FLOOR, each correlation clamped to |rho| <= 0.999,
/// counted in repairs); if it is still not positive definite the step is undone as above.

/// Predict with one tick of wheel travel (m, left and right). Q = J diag(var_l, var_r) J^T plus
/// the yaw random walk, var_w = (rel |d_w|)^2 + abs^2. Non-finite travel: NAV_E_NONFINITE,
/// beyond NAV_MAX_TRAVEL: NAV_E_RANGE; both counted, state unchanged. Precondition: self
/// initialized (else NAV_E_NOT_READY). Changes x, P, sigmas_f and the counters (numerical
/// health above). Cost: 7 motion evaluations, two 3x3 Cholesky factorizations.
nav_status_t nav_ukf_predict(nav_ukf_t *self, nav_real_t d_left, nav_real_t d_right);

/// Fuse one camera frame of n observations (any order; the nearest max_observations by measured
/// range are used, then, if gate_chi2 > 0, each is dropped and counted whose own Mahalanobis
/// distance y^T S_j^-1 y exceeds gate_chi2). After recover_frames frames in a row in which the
/// gate refused every landmark (of at least two), x becomes the least-squares pose of that frame
/// alone and P = diag(recover_std_xy^2, recover_std_xy^2, recover_std_theta^2) (a recovery,
/// counted). n = 0 is a no-op. A non-finite value anywhere: NAV_E_NONFINITE, counted, state
/// unchanged; a map coordinate beyond NAV_MAX_COORD or a range outside [0, NAV_MAX_RANGE]:
/// NAV_E_RANGE, counted, state unchanged. Cost: O(7 (2k)^2 + (2k)^3 / 3) for k fused landmarks.
/// Pre: obs holds n observations (NULL only with 0). Changes: x, P, the counters, the work arrays.
nav_status_t nav_ukf_update(nav_ukf_t *self, const nav_obs_t *obs, uint32_t n);

/// Differential entropy of the pose, eq. 9: 1/2 ln((2 pi e)^3 det P), nats, via Cholesky.
/// Returns NAV_E_ARG for NULL pointers or if P is not positive definite (*h unchanged). Changes
/// nothing in self. Cost: one 3x3 Cholesky factorization.
/// Pre: none (NULL gives NAV_E_ARG).
nav_status_t nav_ukf_entropy(const nav_ukf_t *self, nav_real_t *h);

#ifdef __cplusplus
}
#endif

#endif /* NAV_UKF_H */
