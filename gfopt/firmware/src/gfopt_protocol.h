/* gfopt serial protocol, version 1 (docs/firmware.md is the specification).
 *
 * A frame on the wire is 0x00, COBS(body | crc16), 0x00: the leading delimiter
 * ends whatever garbage came before, so a good frame is never lost to it:
 *   body  = type (u8) | seq (u16, little-endian) | payload
 *   crc16 = CRC-16/CCITT-FALSE (poly 0x1021, init 0xFFFF) over body, big-endian.
 * Multi-byte payload fields are little-endian; floats are IEEE-754 binary32.
 */
#ifndef GFOPT_PROTOCOL_H
#define GFOPT_PROTOCOL_H

#include <stddef.h>
#include <stdint.h>

#define GFOPT_PROTOCOL_VERSION 1u

/* Host -> board */
#define GFOPT_MSG_HELLO 0x01u     /* payload: none */
#define GFOPT_MSG_SAMPLE 0x02u    /* payload: N x int16 raw counts, layout order */
#define GFOPT_MSG_RESET 0x03u     /* payload: none; next expected sample seq := seq */
#define GFOPT_MSG_STATS_REQ 0x04u /* payload: none */
/* Board -> host */
#define GFOPT_MSG_HELLO_REPLY 0x81u /* version u8, N u8, mode u8, board u8, rate f32,
                                       layout hash 8 bytes, window u8 */
#define GFOPT_MSG_ESTIMATE 0x82u    /* 9 x f32: wdot xyz (rad/s^2), w xyz (rad/s), p xyz (m/s^2) */
#define GFOPT_MSG_ACK 0x83u         /* payload: none; acknowledges the command with this seq */
#define GFOPT_MSG_NAK 0x84u         /* seq = next expected sample; payload: reason u8 */
#define GFOPT_MSG_STATS 0x85u       /* 5 x u32: good, bad, resent, out_of_order, samples */
#define GFOPT_MSG_MEASURED 0x86u    /* sensor mode: N x int16 raw counts read by the board */

#define GFOPT_NAK_CORRUPT 1u  /* bad CRC, bad COBS, or an overlong frame */
#define GFOPT_NAK_SEQUENCE 2u /* a sample ahead of the expected one */
#define GFOPT_NAK_MALFORMED 3u /* good CRC but unknown type or wrong length */

#define GFOPT_MODE_SENSORS 0u
#define GFOPT_MODE_FIL 1u

#define GFOPT_BOARD_HOST 1u
#define GFOPT_BOARD_QEMU 2u
#define GFOPT_BOARD_LPC1768 3u

/* Largest body: type + seq + 64 x int16. */
#define GFOPT_MAX_BODY 160u
/* Largest encoded frame: CRC, one COBS byte per 254 (one here), two delimiters. */
#define GFOPT_MAX_WIRE (GFOPT_MAX_BODY + 2u + 2u + 2u)

uint16_t gfopt_crc16(const uint8_t *data, size_t len);

/* COBS-encode len bytes into out (room for len + len/254 + 1); returns the encoded length. */
size_t gfopt_cobs_encode(const uint8_t *in, size_t len, uint8_t *out);
/* COBS-decode len bytes (no delimiter) in place-safe into out (room for len);
 * returns the decoded length or -1 for a malformed block. */
int gfopt_cobs_decode(const uint8_t *in, size_t len, uint8_t *out);

/* Build a whole wire frame (delimiters, COBS, CRC) into wire (GFOPT_MAX_WIRE bytes).
 * Returns its length, or 0 when payload_len is too long. */
size_t gfopt_frame_build(uint8_t type, uint16_t seq, const uint8_t *payload, size_t payload_len,
                         uint8_t *wire);

typedef struct {
    uint8_t type;
    uint16_t seq;
    uint8_t payload[GFOPT_MAX_BODY];
    uint16_t payload_len;
} gfopt_frame_t;

/* Streaming decoder: feed bytes one at a time; it resynchronises on every 0x00. */
typedef struct {
    uint8_t buf[GFOPT_MAX_WIRE];
    uint16_t len;
    uint8_t overflow;
} gfopt_decoder_t;

#define GFOPT_DECODE_NONE 0    /* need more bytes */
#define GFOPT_DECODE_FRAME 1   /* *frame holds a good frame */
#define GFOPT_DECODE_CORRUPT 2 /* a delimited block failed COBS, length or CRC checks */

void gfopt_decoder_init(gfopt_decoder_t *dec);
int gfopt_decoder_push(gfopt_decoder_t *dec, uint8_t byte, gfopt_frame_t *frame);

/* Little-endian field helpers. */
void gfopt_put_u16(uint8_t *p, uint16_t v);
void gfopt_put_u32(uint8_t *p, uint32_t v);
void gfopt_put_f32(uint8_t *p, float v);
uint16_t gfopt_get_u16(const uint8_t *p);
int16_t gfopt_get_i16(const uint8_t *p);

#endif /* GFOPT_PROTOCOL_H */
