/// blurnav's C runtime: the one header a firmware includes. It declares the whole public API:
/// the CAN node (nav_node.h: init, rx on each frame, tick after each SYNC window), the onboard
/// loop it runs (nav_runtime.h), the filter, controller and policy lookup under it, the E2E
/// protection, the CiA 402 master, the CRCs and the status codes. C99; compiles as C++ too (every
/// header has C linkage under __cplusplus).
#ifndef NAV_H
#define NAV_H

/// The runtime's version (the blurnav package's): MAJOR.MINOR.PATCH.
#define NAV_VERSION_MAJOR 0
#define NAV_VERSION_MINOR 2
#define NAV_VERSION_PATCH 0
#define NAV_VERSION_STRING "0.2.0"

/// NAV_STATIC_ASSERT(cond, name): a compile-time check of `cond` at file scope, `name` an
/// identifier saying what is checked (C11 and C++11 say it with the compiler's own message).
#if defined(__cplusplus) && __cplusplus >= 201103L
#define NAV_STATIC_ASSERT(cond, name) static_assert(cond, #name)
#elif defined(__STDC_VERSION__) && __STDC_VERSION__ >= 201112L
#define NAV_STATIC_ASSERT(cond, name) _Static_assert(cond, #name)
#else
#define NAV_STATIC_ASSERT(cond, name) typedef char nav_static_assert_##name[(cond) ? 1 : -1]
#endif

#include "nav_can_frame.h"
#include "nav_cia402.h"
#include "nav_controller.h"
#include "nav_crc32.h"
#include "nav_e2e.h"
#include "nav_node.h"
#include "nav_policy.h"
#include "nav_real.h"
#include "nav_runtime.h"
#include "nav_status.h"
#include "nav_ukf.h"

#endif /* NAV_H */
