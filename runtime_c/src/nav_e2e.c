#include "nav_e2e.h"

uint8_t nav_crc8_update(uint8_t crc, const uint8_t *data, size_t len)
{
    size_t i;
    if (data == NULL) {
        return crc;
    }
    for (i = 0u; i < len; i++) {
        unsigned bit;
        crc = (uint8_t)(crc ^ data[i]);
        for (bit = 0u; bit < 8u; bit++) {
            crc = (uint8_t)(((crc & 0x80u) != 0u) ? ((unsigned)(crc << 1) ^ 0x2Fu) : (unsigned)(crc << 1));
        }
    }
    return crc;
}

nav_status_t nav_e2e_crc(uint16_t data_id, const uint8_t frame[8], uint8_t *crc)
{
    uint8_t id[2];
    uint8_t c;
    if (frame == NULL || crc == NULL) {
        return NAV_E_ARG;
    }
    id[0] = (uint8_t)(data_id & 0xFFu);
    id[1] = (uint8_t)(data_id >> 8);
    c = nav_crc8_update(0xFFu, id, 2u);
    c = nav_crc8_update(c, &frame[1], 7u);
    *crc = (uint8_t)(c ^ 0xFFu);
    return NAV_OK;
}

nav_status_t nav_e2e_tx_init(nav_e2e_tx_t *self)
{
    if (self == NULL) {
        return NAV_E_ARG;
    }
    self->counter = 0u;
    return NAV_OK;
}

nav_status_t nav_e2e_protect(nav_e2e_tx_t *self, uint16_t data_id, uint8_t frame[8])
{
    uint8_t crc = 0u;
    if (self == NULL || frame == NULL) {
        return NAV_E_ARG;
    }
    frame[1] = (uint8_t)((frame[1] & 0xF0u) | (self->counter & 0x0Fu));
    (void)nav_e2e_crc(data_id, frame, &crc);
    frame[0] = crc;
    self->counter = (uint8_t)((self->counter + 1u) & 0x0Fu);
    return NAV_OK;
}

nav_status_t nav_e2e_rx_init(nav_e2e_rx_t *self, uint8_t max_delta)
{
    if (self == NULL || max_delta < 1u || max_delta > 14u) {
        return NAV_E_ARG;
    }
    self->last = 0u;
    self->synced = 0u;
    self->max_delta = max_delta;
    self->ok = 0u;
    self->wrong_length = 0u;
    self->bad_crc = 0u;
    self->repeated = 0u;
    self->wrong_seq = 0u;
    return NAV_OK;
}

nav_status_t nav_e2e_check(nav_e2e_rx_t *self, uint16_t data_id, const uint8_t *frame, size_t len,
                           nav_e2e_result_t *result)
{
    uint8_t crc = 0u;
    uint8_t counter;
    uint8_t delta;
    if (self == NULL || frame == NULL || result == NULL) {
        return NAV_E_ARG;
    }
    if (len != NAV_E2E_LENGTH) {
        self->wrong_length++;
        *result = NAV_E2E_WRONG_LENGTH;
        return NAV_OK;
    }
    (void)nav_e2e_crc(data_id, frame, &crc);
    if (crc != frame[0]) {
        self->bad_crc++;
        *result = NAV_E2E_BAD_CRC;
        return NAV_OK;
    }
    counter = (uint8_t)(frame[1] & 0x0Fu);
    delta = (uint8_t)((counter - self->last) & 0x0Fu);
    if (self->synced == 0u) {
        delta = 1u;
    }
    self->synced = 1u;
    self->last = counter;
    if (delta == 0u) {
        self->repeated++;
        *result = NAV_E2E_REPEATED;
    } else if (delta > self->max_delta) {
        self->wrong_seq++;
        *result = NAV_E2E_WRONG_SEQ;
    } else {
        self->ok++;
        *result = NAV_E2E_OK;
    }
    return NAV_OK;
}
