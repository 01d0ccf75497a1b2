/* hamr_link.c - COBS + CRC-16 framing of the serial link (see hamr_link.h). */
#include "hamr_link.h"

uint16_t hamr_link_crc16(const uint8_t *p, uint32_t n, uint16_t crc)
{
    uint32_t c = crc, i, k;
    for (i = 0; i < n; ++i) {
        c ^= (uint32_t)p[i] << 8;
        for (k = 0; k < 8u; ++k) {
            c = ((c & 0x8000u) != 0u) ? ((c << 1) ^ 0x1021u) : (c << 1);
            c &= 0xFFFFu;
        }
    }
    return (uint16_t)c;
}

uint32_t hamr_link_encode(const uint8_t *payload, uint32_t n, uint8_t *out)
{
    uint8_t raw[HAMR_LINK_MAX_PAYLOAD + 2u];
    uint32_t i, code_at = 0, o = 1, total;
    uint8_t code = 1;
    uint16_t crc;
    if (n == 0u || n > HAMR_LINK_MAX_PAYLOAD) { return 0u; }
    for (i = 0; i < n; ++i) { raw[i] = payload[i]; }
    crc = hamr_link_crc16(payload, n, 0xFFFFu);
    raw[n] = (uint8_t)(crc & 0xFFu);
    raw[n + 1u] = (uint8_t)(crc >> 8);
    total = n + 2u;
    /* COBS: each code byte gives the distance to the next zero (or block end, 0xFF) */
    for (i = 0; i < total; ++i) {
        if (raw[i] == 0u) {
            out[code_at] = code;
            code_at = o++;
            code = 1;
        } else {
            out[o++] = raw[i];
            ++code;
            if (code == 0xFFu) {
                out[code_at] = code;
                code_at = o++;
                code = 1;
            }
        }
    }
    out[code_at] = code;
    out[o++] = 0u;
    return o;
}

void hamr_link_rx_init(hamr_link_rx_t *rx)
{
    rx->n = 0;
    rx->bad_frames = 0;
    rx->overflow = 0;
}

static int hamr_link_finish(hamr_link_rx_t *rx, uint8_t *payload, uint32_t *len)
{
    uint32_t i = 0, o = 0, k;
    uint16_t crc;
    while (i < rx->n) {
        uint32_t code = rx->buf[i++];
        if (code == 0u || i + code - 1u > rx->n) { return 0; }
        for (k = 1; k < code; ++k) {
            if (o >= HAMR_LINK_MAX_PAYLOAD + 2u) { return 0; }
            payload[o++] = rx->buf[i++];
        }
        if (code != 0xFFu && i < rx->n) {
            if (o >= HAMR_LINK_MAX_PAYLOAD + 2u) { return 0; }
            payload[o++] = 0u;
        }
    }
    if (o < 3u) { return 0; }
    crc = hamr_link_crc16(payload, o - 2u, 0xFFFFu);
    if (payload[o - 2u] != (uint8_t)(crc & 0xFFu) || payload[o - 1u] != (uint8_t)(crc >> 8)) {
        return 0;
    }
    *len = o - 2u;
    return 1;
}

int hamr_link_rx_byte(hamr_link_rx_t *rx, uint8_t b, uint8_t *payload, uint32_t *len)
{
    int ok;
    if (b != 0u) {
        if (rx->n < HAMR_LINK_MAX_FRAME) { rx->buf[rx->n++] = b; } else { rx->overflow = 1; }
        return 0;
    }
    if (rx->n == 0u && rx->overflow == 0u) { return 0; }   /* idle delimiters */
    ok = (rx->overflow == 0u) ? hamr_link_finish(rx, payload, len) : 0;
    if (ok == 0) { ++rx->bad_frames; }
    rx->n = 0;
    rx->overflow = 0;
    return ok;
}
