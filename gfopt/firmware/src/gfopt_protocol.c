/* COBS framing, CRC-16/CCITT-FALSE and the streaming frame decoder. */
#include "gfopt_protocol.h"

#include <string.h>

uint16_t gfopt_crc16(const uint8_t *data, size_t len)
{
    uint16_t crc = 0xFFFFu;
    size_t i;
    int bit;
    for (i = 0; i < len; ++i) {
        crc ^= (uint16_t)((uint16_t)data[i] << 8);
        for (bit = 0; bit < 8; ++bit) {
            crc = (crc & 0x8000u) ? (uint16_t)((crc << 1) ^ 0x1021u) : (uint16_t)(crc << 1);
        }
    }
    return crc;
}

size_t gfopt_cobs_encode(const uint8_t *in, size_t len, uint8_t *out)
{
    size_t read = 0, write = 1, code_at = 0;
    uint8_t code = 1;
    while (read < len) {
        if (in[read] == 0) {
            out[code_at] = code;
            code = 1;
            code_at = write++;
        } else {
            out[write++] = in[read];
            if (++code == 0xFF) {
                out[code_at] = code;
                code = 1;
                code_at = write++;
            }
        }
        ++read;
    }
    out[code_at] = code;
    return write;
}

int gfopt_cobs_decode(const uint8_t *in, size_t len, uint8_t *out, size_t out_size)
{
    size_t read = 0, write = 0;
    while (read < len) {
        uint8_t code = in[read];
        size_t i;
        if (code == 0 || read + code > len) {
            return -1;
        }
        ++read;
        for (i = 1; i < code; ++i) {
            if (in[read] == 0 || write >= out_size) {
                return -1;
            }
            out[write++] = in[read++];
        }
        if (code != 0xFF && read < len) {
            if (write >= out_size) {
                return -1;
            }
            out[write++] = 0;
        }
    }
    return (int)write;
}

size_t gfopt_frame_build(uint8_t type, uint16_t seq, const uint8_t *payload, size_t payload_len,
                         uint8_t *wire)
{
    uint8_t body[GFOPT_MAX_BODY + 2u];
    size_t n, len;
    uint16_t crc;
    if (payload_len + 3u > GFOPT_MAX_BODY) {
        return 0;
    }
    body[0] = type;
    gfopt_put_u16(body + 1, seq);
    if (payload_len > 0) {
        memcpy(body + 3, payload, payload_len);
    }
    n = payload_len + 3u;
    crc = gfopt_crc16(body, n);
    body[n] = (uint8_t)(crc >> 8);
    body[n + 1] = (uint8_t)(crc & 0xFFu);
    wire[0] = 0;
    len = 1u + gfopt_cobs_encode(body, n + 2u, wire + 1);
    wire[len++] = 0;
    return len;
}

void gfopt_decoder_init(gfopt_decoder_t *dec)
{
    dec->len = 0;
    dec->overflow = 0;
}

static int finish_block(gfopt_decoder_t *dec, gfopt_frame_t *frame)
{
    uint8_t body[GFOPT_MAX_WIRE];
    int n;
    uint16_t crc;
    if (dec->overflow) {
        return GFOPT_DECODE_CORRUPT;
    }
    if (dec->len == 0) {
        return GFOPT_DECODE_NONE; /* back-to-back delimiters: idle line, not an error */
    }
    n = gfopt_cobs_decode(dec->buf, dec->len, body, sizeof body);
    if (n < 5 || (size_t)n - 2u > GFOPT_MAX_BODY) {
        return GFOPT_DECODE_CORRUPT;
    }
    crc = (uint16_t)(((uint16_t)body[n - 2] << 8) | body[n - 1]);
    if (gfopt_crc16(body, (size_t)n - 2u) != crc) {
        return GFOPT_DECODE_CORRUPT;
    }
    frame->type = body[0];
    frame->seq = gfopt_get_u16(body + 1);
    frame->payload_len = (uint16_t)(n - 5);
    memcpy(frame->payload, body + 3, frame->payload_len);
    return GFOPT_DECODE_FRAME;
}

int gfopt_decoder_push(gfopt_decoder_t *dec, uint8_t byte, gfopt_frame_t *frame)
{
    int result;
    if (byte != 0) {
        if (dec->len < sizeof dec->buf) {
            dec->buf[dec->len++] = byte;
        } else {
            dec->overflow = 1;
        }
        return GFOPT_DECODE_NONE;
    }
    result = finish_block(dec, frame);
    dec->len = 0;
    dec->overflow = 0;
    return result;
}

void gfopt_put_u16(uint8_t *p, uint16_t v)
{
    p[0] = (uint8_t)(v & 0xFFu);
    p[1] = (uint8_t)(v >> 8);
}

void gfopt_put_u32(uint8_t *p, uint32_t v)
{
    p[0] = (uint8_t)(v & 0xFFu);
    p[1] = (uint8_t)((v >> 8) & 0xFFu);
    p[2] = (uint8_t)((v >> 16) & 0xFFu);
    p[3] = (uint8_t)(v >> 24);
}

void gfopt_put_f32(uint8_t *p, float v)
{
    uint32_t bits;
    memcpy(&bits, &v, sizeof bits);
    gfopt_put_u32(p, bits);
}

void gfopt_put_f32_nan(uint8_t *p)
{
    gfopt_put_u32(p, 0x7FC00000u);
}

uint32_t gfopt_get_u32(const uint8_t *p)
{
    return (uint32_t)p[0] | ((uint32_t)p[1] << 8) | ((uint32_t)p[2] << 16) |
           ((uint32_t)p[3] << 24);
}

uint16_t gfopt_get_u16(const uint8_t *p)
{
    return (uint16_t)(p[0] | ((uint16_t)p[1] << 8));
}

int16_t gfopt_get_i16(const uint8_t *p)
{
    uint16_t v = gfopt_get_u16(p);
    return (int16_t)(v >= 0x8000u ? (int32_t)v - 65536 : (int32_t)v);
}
