/// End-to-end protection of safety-relevant CAN frames, after AUTOSAR E2E profile 11: a CRC-8
/// (AUTOSAR CRC-8H2F: polynomial 0x2F, start 0xFF, final XOR 0xFF) in byte 0 over the 16-bit data ID
/// (little-endian, not transmitted) and bytes 1..7, and a 4-bit alive counter in the low nibble
/// of byte 1. blurnav uses the CAN ID as the data ID.
#ifndef NAV_E2E_H
#define NAV_E2E_H

#include <stddef.h>
#include <stdint.h>

#include "nav_status.h"

#ifdef __cplusplus
extern "C" {
#endif

#define NAV_E2E_LENGTH 8u ///< protected frames are always 8 bytes

/// Outcome of checking one received frame.
typedef enum nav_e2e_result {
    NAV_E2E_OK = 0,           ///< valid and in sequence (counter advanced by 1..max_delta)
    NAV_E2E_WRONG_LENGTH = 1, ///< not 8 bytes
    NAV_E2E_BAD_CRC = 2,      ///< CRC mismatch: corrupted, or another data ID
    NAV_E2E_REPEATED = 3,     ///< same counter as the last accepted frame (a repeat or replay)
    NAV_E2E_WRONG_SEQ = 4     ///< counter jumped by more than max_delta (or went back); resynced
} nav_e2e_result_t;

/// Sender state: the next alive counter.
typedef struct nav_e2e_tx {
    uint8_t counter;
} nav_e2e_tx_t;

/// Receiver state and its fault counters.
typedef struct nav_e2e_rx {
    uint8_t last;     ///< counter of the last frame whose CRC was valid
    uint8_t synced;   ///< 0 until the first valid frame
    uint8_t max_delta;///< largest accepted counter step (1 = no frame may be lost)
    uint32_t ok, wrong_length, bad_crc, repeated, wrong_seq;
} nav_e2e_rx_t;

/// CRC-8H2F register update over len bytes (no start value or final XOR applied).
/// Pre: data holds len bytes (NULL returns crc). Changes: nothing. Cost: 8 shifts per byte.
uint8_t nav_crc8_update(uint8_t crc, const uint8_t *data, size_t len);

/// The protection CRC of an 8-byte frame for data_id (byte 0 of the frame is not covered).
/// Pre: none (NULL gives NAV_E_ARG). Changes: *crc on NAV_OK only. Cost: 9 bytes of CRC-8.
nav_status_t nav_e2e_crc(uint16_t data_id, const uint8_t frame[8], uint8_t *crc);

/// Pre: none (NULL gives NAV_E_ARG). Changes: *self (counter 0). Cost: constant.
nav_status_t nav_e2e_tx_init(nav_e2e_tx_t *self);
/// Write the alive counter into the low nibble of frame[1] and the CRC into frame[0], then
/// advance the counter. Bytes 1 (high nibble) .. 7 are the caller's payload.
/// Pre: frame holds 8 bytes (NULL gives NAV_E_ARG). Changes: frame[0], the low nibble of frame[1],
/// self->counter. Cost: 9 bytes of CRC-8.
nav_status_t nav_e2e_protect(nav_e2e_tx_t *self, uint16_t data_id, uint8_t frame[8]);

/// max_delta in 1..14.
/// Pre: none (NULL or max_delta outside 1..14 give NAV_E_ARG, nothing changed). Changes: *self.
/// Cost: constant.
nav_status_t nav_e2e_rx_init(nav_e2e_rx_t *self, uint8_t max_delta);
/// Check one frame of len bytes; *result says why it is refused (and the matching counter in
/// the state is incremented). After WRONG_SEQ the receiver resyncs to that frame's counter, so
/// one long gap costs one frame, not the link.
/// Pre: frame holds len bytes (NULL gives NAV_E_ARG, nothing changed). Changes: *result, the
/// counter of the outcome, last/synced when the CRC holds. Cost: 9 bytes of CRC-8.
nav_status_t nav_e2e_check(nav_e2e_rx_t *self, uint16_t data_id, const uint8_t *frame, size_t len,
                           nav_e2e_result_t *result);

#ifdef __cplusplus
}
#endif

#endif /* NAV_E2E_H */
