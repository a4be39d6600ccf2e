#include "nav_crc32.h"

uint32_t nav_crc32_update(uint32_t crc, const uint8_t *data, size_t len)
{
    size_t i;
    int bit;
    crc = ~crc;
    for (i = 0; i < len; ++i) {
        crc ^= data[i];
        for (bit = 0; bit < 8; ++bit) {
            crc = (crc >> 1) ^ (0xEDB88320u & (0u - (crc & 1u)));
        }
    }
    return ~crc;
}

uint32_t nav_crc32_u32(uint32_t crc, uint32_t word)
{
    /* the word's four bytes, LSB first: in the reflected CRC that is the whole word XORed in at
       once, then 32 shifts (each byte's bits reach bit 0 in the order its own 8 shifts would) */
    int bit;
    crc = ~crc ^ word;
    for (bit = 0; bit < 32; ++bit) {
        crc = (crc >> 1) ^ (0xEDB88320u & (0u - (crc & 1u)));
    }
    return ~crc;
}
