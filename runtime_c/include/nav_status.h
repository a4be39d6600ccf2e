/// Status codes of every public nav_ function, and their names.
#ifndef NAV_STATUS_H
#define NAV_STATUS_H

#ifdef __cplusplus
extern "C" {
#endif

/// Every public function returns one of these; NAV_OK is zero.
typedef enum nav_status {
    NAV_OK = 0,          ///< success
    NAV_E_ARG = 1,       ///< a NULL pointer or an out-of-range argument
    NAV_E_NONFINITE = 2, ///< an input was NaN or infinite; nothing was changed
    NAV_E_CRC = 3,       ///< corrupt data: a frame or the policy data fail their CRC
    NAV_E_VERSION = 4,   ///< the policy data have another format version
    NAV_E_NOT_READY = 5, ///< the object was not initialized successfully
    NAV_E_NUMERIC = 6,   ///< a step gave a non-finite or unrepairable result; state restored
    NAV_E_RANGE = 7,     ///< an input outside its physical range; nothing was changed
    NAV_E_TIMEOUT = 8,   ///< a peripheral did not complete a handshake within its bound
    NAV_E_BUSY = 9,      ///< no free hardware resource (every transmit mailbox is pending)
    NAV_E_STALE = 10,    ///< a frame intact but not fresh: its counter repeated or out of sequence
    NAV_STATUS_COUNT = 11 ///< number of codes (keep last)
} nav_status_t;

/// Name of a status code ("NAV_OK", ...), or "NAV_E_UNKNOWN". Constant time.
/// Pre: none. Changes: nothing. Cost: constant.
const char *nav_status_name(nav_status_t status);

#ifdef __cplusplus
}
#endif

#endif /* NAV_STATUS_H */
