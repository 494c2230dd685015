/* The board-independent firmware: frame handling, FIL and sensor modes. */
#ifndef GFOPT_APP_H
#define GFOPT_APP_H

#include <stdint.h>

#include "gfopt_board.h"
#include "gfopt_estimator.h"
#include "gfopt_protocol.h"

/* Estimates kept for answering the host's requests (a power of two). */
#define GFOPT_APP_RING 64u
/* Samples ahead of the expected one the board keeps (selective repeat; a power
 * of two, at most 32: the SACK bitmap). The host's window is at most this. */
#define GFOPT_APP_RX_WINDOW 32u
/* Samples kept ahead, in sequence, between two SACKs (a new gap always gets one). */
#define GFOPT_APP_SACK_EVERY 4u
/* Longest gap of missing samples the estimator spans; a longer one restarts it. */
#define GFOPT_APP_MAX_GAP 64u
/* Received bytes one pass of the main loop handles at most (then the watchdog
 * is fed): about two sample frames, at most two estimates sent (7.8 ms at
 * 115200 baud). */
#define GFOPT_APP_POLL_BYTES 64u
/* Signals per sample the receive buffer holds. */
#ifndef GFOPT_APP_MAX_SENSORS
#define GFOPT_APP_MAX_SENSORS GFOPT_MAX_SENSORS
#endif

typedef struct {
    uint32_t good;         /* frames with a good CRC */
    uint32_t bad;          /* delimited blocks rejected (COBS, length, CRC) or malformed */
    uint32_t resent;       /* estimates sent again on the host's request */
    uint32_t out_of_order; /* samples that arrived ahead of the expected one (kept) */
    uint32_t samples;      /* samples processed (missing ones included) */
    uint32_t duplicates;   /* samples received again after they were processed or kept */
    uint32_t missing;      /* samples marked missing (a chip not read) */
    uint32_t restarts;     /* estimator restarts after a gap longer than GFOPT_APP_MAX_GAP */
} gfopt_stats_t;

typedef struct {
    gfopt_estimator_t est;
    gfopt_decoder_t dec;
    gfopt_frame_t frame;
    gfopt_stats_t stats;
    /* Estimates of the last GFOPT_APP_RING samples, for resends. */
    gfopt_output_t ring[GFOPT_APP_RING];
    uint16_t ring_seq[GFOPT_APP_RING];
    uint8_t ring_flags[GFOPT_APP_RING];
    uint8_t ring_valid[GFOPT_APP_RING];
    /* Samples received ahead of next_seq, waiting for the gap to fill. */
    int16_t rx_counts[GFOPT_APP_RX_WINDOW][GFOPT_APP_MAX_SENSORS];
    uint16_t rx_seq[GFOPT_APP_RX_WINDOW];
    uint8_t rx_chips[GFOPT_APP_RX_WINDOW];
    uint8_t rx_valid[GFOPT_APP_RX_WINDOW];
    /* Missing-sample policy: the last whole sample and the gap since it. */
    int16_t last_counts[GFOPT_APP_MAX_SENSORS];
    uint16_t gap;
    uint8_t have_last;
    uint8_t all_chips;          /* bitmap of every wired chip (1 << chips) - 1 */
    uint8_t n_chips;
    const uint8_t *layout_hash; /* 8 bytes */
    uint16_t next_seq;          /* next sample expected in FIL mode */
    uint16_t highest_kept;      /* the latest sample kept ahead (valid while ahead_since_sack) */
    uint8_t ahead_since_sack;   /* samples kept ahead since the last SACK (0: none kept) */
    uint16_t sensor_seq;        /* sequence of samples in sensor mode */
    uint8_t mode;
} gfopt_app_t;

/* n_chips: chips the layout uses (bits of the SAMPLE chip bitmap). */
int gfopt_app_init(gfopt_app_t *app, const gfopt_config_t *config, const uint8_t *layout_hash,
                   uint8_t n_chips);
/* Handle one received byte. */
void gfopt_app_byte(gfopt_app_t *app, uint8_t byte);
/* Poll the board once: at most GFOPT_APP_POLL_BYTES received bytes, then
 * (sensor mode) a due sample, then the watchdog; idle when there was nothing
 * to do. */
void gfopt_app_poll(gfopt_app_t *app);
/* One sample with chip bitmap `chips` through the missing-sample policy:
 * a whole sample (every chip's bit set) is processed, spanning any gap before
 * it; otherwise the sample is marked missing. Returns the ESTIMATE flags. */
uint8_t gfopt_app_process(gfopt_app_t *app, const int16_t *counts, uint8_t chips,
                          gfopt_output_t *out);

#endif /* GFOPT_APP_H */
