/* hamr_link.c - COBS + CRC-16 framing of the serial link (see hamr_link.h). */
#include "hamr_link.h"

uint16_t hamr_link_crc16(const uint8_t *p, uint32_t n, uint16_t crc)
{
    uint32_t c = crc;
    uint32_t i;
    uint32_t k;
    for (i = 0u; i < n; ++i) {
        c ^= (uint32_t)p[i] << 8;
        for (k = 0u; k < 8u; ++k) {
            c = ((c & 0x8000u) != 0u) ? ((c << 1) ^ 0x1021u) : (c << 1);
            c &= 0xFFFFu;
        }
    }
    return (uint16_t)c;
}

uint32_t hamr_link_encode(const uint8_t *payload, uint32_t n, uint8_t *out)
{
    uint8_t raw[HAMR_LINK_MAX_PAYLOAD + 2u];
    uint32_t i;
    uint32_t code_at = 0u;
    uint32_t o = 1u;
    uint32_t total;
    uint8_t code = 1u;
    uint16_t crc;
    if ((n == 0u) || (n > HAMR_LINK_MAX_PAYLOAD)) {
        o = 0u;   /* nothing to send: an empty or oversized payload is refused */
    } else {
        for (i = 0u; i < n; ++i) { raw[i] = payload[i]; }
        crc = hamr_link_crc16(payload, n, 0xFFFFu);
        raw[n] = (uint8_t)(crc & 0xFFu);
        raw[n + 1u] = (uint8_t)(crc >> 8);
        total = n + 2u;
        /* COBS: each code byte gives the distance to the next zero (or block end, 0xFF) */
        for (i = 0u; i < total; ++i) {
            if (raw[i] == 0u) {
                out[code_at] = code;
                code_at = o;
                ++o;
                code = 1u;
            } else {
                out[o] = raw[i];
                ++o;
                ++code;
                if (code == 0xFFu) {
                    out[code_at] = code;
                    code_at = o;
                    ++o;
                    code = 1u;
                }
            }
        }
        out[code_at] = code;
        out[o] = 0u;
        ++o;
    }
    return o;
}

void hamr_link_rx_init(hamr_link_rx_t *rx)
{
    rx->n = 0u;
    rx->bad_frames = 0u;
    rx->overflow = 0u;
}

/* COBS-decode and CRC-check the frame in rx->buf: 1 and the payload, or 0 (bad frame). */
static int hamr_link_finish(const hamr_link_rx_t *rx, uint8_t *payload, uint32_t *len)
{
    uint32_t i = 0u;
    uint32_t o = 0u;
    uint32_t k;
    uint16_t crc;
    int ok = 1;
    while ((ok != 0) && (i < rx->n)) {
        const uint32_t code = rx->buf[i];
        ++i;
        if ((code == 0u) || ((i + code) > (rx->n + 1u))) {
            ok = 0;   /* a block running past the frame */
        } else {
            for (k = 1u; (ok != 0) && (k < code); ++k) {
                if (o >= (HAMR_LINK_MAX_PAYLOAD + 2u)) {
                    ok = 0;
                } else {
                    payload[o] = rx->buf[i];
                    ++o;
                    ++i;
                }
            }
            if ((ok != 0) && (code != 0xFFu) && (i < rx->n)) {
                if (o >= (HAMR_LINK_MAX_PAYLOAD + 2u)) {
                    ok = 0;
                } else {
                    payload[o] = 0u;
                    ++o;
                }
            }
        }
    }
    if ((ok != 0) && (o < 3u)) { ok = 0; }
    if (ok != 0) {
        crc = hamr_link_crc16(payload, o - 2u, 0xFFFFu);
        if ((payload[o - 2u] != (uint8_t)(crc & 0xFFu)) || (payload[o - 1u] != (uint8_t)(crc >> 8))) {
            ok = 0;
        } else {
            *len = o - 2u;
        }
    }
    return ok;
}

int hamr_link_rx_byte(hamr_link_rx_t *rx, uint8_t b, uint8_t *payload, uint32_t *len)
{
    int ok = 0;
    if (b != 0u) {
        if (rx->n < HAMR_LINK_MAX_FRAME) {
            rx->buf[rx->n] = b;
            rx->n = rx->n + 1u;
        } else {
            rx->overflow = 1u;
        }
    } else if ((rx->n != 0u) || (rx->overflow != 0u)) {   /* else an idle delimiter */
        ok = (rx->overflow == 0u) ? hamr_link_finish(rx, payload, len) : 0;
        if (ok == 0) { rx->bad_frames = rx->bad_frames + 1u; }
        rx->n = 0u;
        rx->overflow = 0u;
    } else {
        /* idle delimiter between frames: nothing to do */
    }
    return ok;
}
