/// CRC-32 (IEEE 802.3: reflected polynomial 0xEDB88320, init and final XOR 0xFFFFFFFF), the
/// CRC of zlib.crc32. Bitwise, no table: 8 shifts per byte, no static memory.
#ifndef NAV_CRC32_H
#define NAV_CRC32_H

#include <stddef.h>
#include <stdint.h>

#ifdef __cplusplus
extern "C" {
#endif

/// Continue a CRC-32 over `len` bytes; start with crc = 0. O(len).
/// Pre: data holds len bytes (may be NULL only when len is 0). Changes: nothing. Cost: 8 shifts per
/// byte.
uint32_t nav_crc32_update(uint32_t crc, const uint8_t *data, size_t len);

/// Continue a CRC-32 over the 4 bytes of a 32-bit word, least significant byte first
/// (the byte order the generator uses, whatever the host's).
/// Pre: none. Changes: nothing. Cost: 32 shifts.
uint32_t nav_crc32_u32(uint32_t crc, uint32_t word);

#ifdef __cplusplus
}
#endif

#endif /* NAV_CRC32_H */
