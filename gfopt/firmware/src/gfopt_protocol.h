/* gfopt serial protocol, version 4 (docs/firmware.md is the specification).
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

/* The versions this firmware speaks (the hello negotiates one of them). */
#define GFOPT_PROTOCOL_VERSION 4u
#define GFOPT_PROTOCOL_VERSION_MIN 4u

/* Host -> board */
#define GFOPT_MSG_HELLO 0x01u     /* payload: lowest u8, highest u8 version the host speaks */
#define GFOPT_MSG_SAMPLE 0x02u    /* chips u8 (bit k: chip k read) | N x int16 raw counts */
#define GFOPT_MSG_RESET 0x03u     /* mode u8 (optional); next expected sample seq := seq */
#define GFOPT_MSG_STATS_REQ 0x04u /* payload: none */
#define GFOPT_MSG_EST_REQ 0x05u   /* seq = request id; first u16, also u32: estimate first and
                                     first + 1 + i for each bit i are resent, then a SACK
                                     answers, twice; empty: a probe, the SACKs alone answer */
/* Test builds only (GFOPT_TEST_HOOKS): the board faults on purpose. */
#define GFOPT_MSG_TEST_FAULT 0x7Fu
/* Board -> host */
#define GFOPT_MSG_HELLO_REPLY 0x81u /* see gfopt_app.c (docs/firmware.md, section 4) */
#define GFOPT_MSG_ESTIMATE 0x82u    /* flags u8 | 9 x f32: wdot xyz (rad/s^2), w xyz (rad/s),
                                       p xyz (m/s^2) */
#define GFOPT_MSG_ACK 0x83u         /* status u8 (GFOPT_ACK_*); acknowledges the command seq */
#define GFOPT_MSG_SACK 0x84u        /* seq = next expected sample; held u32, kind u8, trigger u16 */
#define GFOPT_MSG_STATS 0x85u       /* link and per-chip counters (gfopt_app.c) */
#define GFOPT_MSG_MEASURED 0x86u    /* sensor mode: chips u8 | N x int16 raw counts */

/* ESTIMATE flags */
#define GFOPT_EST_MISSING 0x01u /* the sample was missing: no values (NaN) */
#define GFOPT_EST_RESTART 0x02u /* the estimator restarted at this sample (gap too long) */

/* ACK status */
#define GFOPT_ACK_DONE 0u
#define GFOPT_ACK_NO_SENSORS 1u /* RESET into sensor mode refused: not every chip answered */

/* SACK kind: what made the board send it (trigger = that frame's seq) */
#define GFOPT_SACK_AHEAD 1u   /* a sample ahead of the expected one arrived */
#define GFOPT_SACK_REQUEST 2u /* the answer to an EST_REQ (after the resent estimates) */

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
/* COBS-decode len bytes (no delimiter) into out, which holds out_size bytes;
 * returns the decoded length, or -1 for a malformed block or one whose
 * decoded length would exceed out_size (nothing is written past it). */
int gfopt_cobs_decode(const uint8_t *in, size_t len, uint8_t *out, size_t out_size);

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
/* A quiet NaN (no libm): the values of a missing sample's estimate. */
void gfopt_put_f32_nan(uint8_t *p);
uint16_t gfopt_get_u16(const uint8_t *p);
int16_t gfopt_get_i16(const uint8_t *p);
uint32_t gfopt_get_u32(const uint8_t *p);

#endif /* GFOPT_PROTOCOL_H */
