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
    uint8_t b[4];
    b[0] = (uint8_t)(word & 0xFFu);
    b[1] = (uint8_t)((word >> 8) & 0xFFu);
    b[2] = (uint8_t)((word >> 16) & 0xFFu);
    b[3] = (uint8_t)((word >> 24) & 0xFFu);
    return nav_crc32_update(crc, b, 4u);
}
