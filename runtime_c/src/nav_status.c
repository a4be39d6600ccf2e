#include "nav_status.h"

/* One entry per code, in the order of the enum: tests/test_c_policy.py checks they line up. */
static const char *const nav_status_names[NAV_STATUS_COUNT] = {
    "NAV_OK",          "NAV_E_ARG",       "NAV_E_NONFINITE", "NAV_E_CRC",
    "NAV_E_VERSION",   "NAV_E_NOT_READY", "NAV_E_NUMERIC",   "NAV_E_RANGE",
    "NAV_E_TIMEOUT",   "NAV_E_BUSY",      "NAV_E_STALE",
};

const char *nav_status_name(nav_status_t status)
{
    if ((unsigned)status >= (unsigned)NAV_STATUS_COUNT) { /* also negative values */
        return "NAV_E_UNKNOWN";
    }
    return nav_status_names[status];
}
