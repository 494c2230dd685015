/* The board-independent firmware: frame handling, FIL and sensor modes. */
#ifndef GFOPT_APP_H
#define GFOPT_APP_H

#include <stdint.h>

#include "gfopt_estimator.h"
#include "gfopt_protocol.h"

/* Estimates kept for answering re-sent samples (a power of two). */
#define GFOPT_APP_RING 64u

typedef struct {
    uint32_t good;         /* frames with a good CRC */
    uint32_t bad;          /* delimited blocks rejected (COBS, length, CRC) */
    uint32_t resent;       /* estimates sent again for a re-sent sample */
    uint32_t out_of_order; /* samples ahead of the expected sequence number */
    uint32_t samples;      /* samples processed */
} gfopt_stats_t;

typedef struct {
    gfopt_estimator_t est;
    gfopt_decoder_t dec;
    gfopt_frame_t frame;
    gfopt_stats_t stats;
    gfopt_output_t ring[GFOPT_APP_RING];
    uint16_t ring_seq[GFOPT_APP_RING];
    uint8_t ring_valid[GFOPT_APP_RING];
    const uint8_t *layout_hash; /* 8 bytes */
    uint16_t next_seq;          /* next sample expected in FIL mode */
    uint16_t sensor_seq;        /* sequence of samples in sensor mode */
    uint16_t blocks_since_nak;
    uint8_t nak_sent;           /* a NAK for next_seq is outstanding */
    uint8_t mode;
} gfopt_app_t;

int gfopt_app_init(gfopt_app_t *app, const gfopt_config_t *config, const uint8_t *layout_hash);
/* Handle one received byte. */
void gfopt_app_byte(gfopt_app_t *app, uint8_t byte);
/* Poll the board once: received bytes, then (sensor mode) a due sample. */
void gfopt_app_poll(gfopt_app_t *app);

#endif /* GFOPT_APP_H */
