/// The scalar type of the runtime, chosen at compile time: float for the target, double (define
/// NAV_REAL_DOUBLE) for the parity tests against the Python runtime.
#ifndef NAV_REAL_H
#define NAV_REAL_H

#include <math.h>

#ifdef __cplusplus
extern "C" {
#endif

#ifdef NAV_REAL_DOUBLE
typedef double nav_real_t;
#define NAV_R(x) (x)
#define nav_sqrt sqrt
#define nav_sin sin
#define nav_cos cos
#define nav_atan2 atan2
#define nav_log log
#define nav_fabs fabs
#define nav_fmod fmod
#define nav_hypot hypot
#define nav_copysign copysign
#else
typedef float nav_real_t;
#define NAV_R(x) (x##f)
#define nav_sqrt sqrtf
#define nav_sin sinf
#define nav_cos cosf
#define nav_atan2 atan2f
#define nav_log logf
#define nav_fabs fabsf
#define nav_fmod fmodf
#define nav_hypot nav_hypotf
#define nav_copysign copysignf
#endif

#define NAV_PI NAV_R(3.14159265358979323846)

#ifndef NAV_REAL_DOUBLE
/// hypotf without its guard against overflow, which metre-scale operands never need (below
/// 1e19 the squares stay finite), within 1.2 ulp of the exact value: 0.4 KiB less flash.
static inline float nav_hypotf(float a, float b)
{
    return sqrtf(a * a + b * b);
}
#endif

/// Wrap an angle to [-pi, pi), as Python's (a + pi) % (2 pi) - pi (floored modulo).
static inline nav_real_t nav_wrap(nav_real_t a)
{
    const nav_real_t two_pi = NAV_R(2.0) * NAV_PI;
    nav_real_t r = nav_fmod(a + NAV_PI, two_pi);
    if (r < NAV_R(0.0)) {
        r += two_pi;
    }
    return r - NAV_PI;
}

#ifdef __cplusplus
}
#endif

#endif /* NAV_REAL_H */
