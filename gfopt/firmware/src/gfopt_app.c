/* The board-independent firmware: frame handling, FIL and sensor modes.
 *
 * FIL mode (protocol version 4, windowed selective repeat): the host sends
 * SAMPLE frames; the board processes them strictly in sequence order (the
 * estimator integrates) and answers each with an ESTIMATE of the same sequence
 * number. A sample that arrives ahead of the expected one is kept (up to
 * GFOPT_APP_RX_WINDOW ahead) and answered with a SACK: the expected sequence
 * number and a bitmap of the samples kept, so the host resends only what is
 * missing. An EST_REQ from the host names the estimates it lacks; the board
 * resends those from its ring and answers with a SACK, twice (an empty EST_REQ
 * is a probe: the SACKs alone). Nothing that arrived is ever asked for again.
 *
 * Missing samples (a chip not read): the sequence advances, the sample is
 * marked missing (its ESTIMATE carries GFOPT_EST_MISSING and no values), and
 * the next whole sample spans the gap: the estimator takes one RK4 step of the
 * true period h per sample period, with the raw counts interpolated linearly
 * between the last whole sample and this one (so a(t) is linear across the
 * gap, as within one step). A gap longer than GFOPT_APP_MAX_GAP restarts the
 * estimator at the new sample with the last rate (GFOPT_EST_RESTART).
 */
#include "gfopt_app.h"

#include <string.h>

#include "gfopt_layout_config.h"

#define ESTIMATE_PAYLOAD 37u
#define HELLO_PAYLOAD 35u
#define STATS_LINK_WORDS 9u
#define STATS_CHIP_BYTES 17u
/* Chips a STATS frame reports (payload room). */
#define STATS_MAX_CHIPS 7u

/* The watchdog is fed on progress: once per pass of the main loop, whose work
 * is bounded (GFOPT_APP_POLL_BYTES received bytes, one due sample), and after
 * each estimate of a long burst (the kept samples a filled gap releases, the
 * estimates one EST_REQ names), so that no pass runs long enough to starve it
 * while the receive ring never empties. */
static void progress(void) { board_watchdog_feed(); }

static void send(uint8_t type, uint16_t seq, const uint8_t *payload, size_t len)
{
    uint8_t wire[GFOPT_MAX_WIRE];
    size_t n = gfopt_frame_build(type, seq, payload, len, wire);
    board_write(wire, n);
}

static void send_estimate(uint16_t seq, uint8_t flags, const gfopt_output_t *out)
{
    uint8_t payload[ESTIMATE_PAYLOAD];
    int i;
    payload[0] = flags;
    for (i = 0; i < 3; ++i) {
        if (flags & GFOPT_EST_MISSING) {
            gfopt_put_f32_nan(payload + 1 + 4 * i);
            gfopt_put_f32_nan(payload + 13 + 4 * i);
            gfopt_put_f32_nan(payload + 25 + 4 * i);
        } else {
            gfopt_put_f32(payload + 1 + 4 * i, out->wdot[i]);
            gfopt_put_f32(payload + 13 + 4 * i, out->w[i]);
            gfopt_put_f32(payload + 25 + 4 * i, out->p[i]);
        }
    }
    send(GFOPT_MSG_ESTIMATE, seq, payload, sizeof payload);
}

/* The receive state: next expected sample, bitmap of the samples kept ahead. */
static void send_sack(const gfopt_app_t *app, uint8_t kind, uint16_t trigger)
{
    uint8_t payload[7];
    uint32_t held = 0;
    unsigned i;
    for (i = 0; i + 1u < GFOPT_APP_RX_WINDOW; ++i) {
        const uint16_t seq = (uint16_t)(app->next_seq + 1u + i);
        const unsigned slot = seq & (GFOPT_APP_RX_WINDOW - 1u);
        if (app->rx_valid[slot] && app->rx_seq[slot] == seq) {
            held |= (uint32_t)1u << i;
        }
    }
    gfopt_put_u32(payload, held);
    payload[4] = kind;
    gfopt_put_u16(payload + 5, trigger);
    send(GFOPT_MSG_SACK, app->next_seq, payload, sizeof payload);
}

static void reset_fil(gfopt_app_t *app, uint16_t first_seq)
{
    gfopt_estimator_reset(&app->est, NULL);
    memset(&app->stats, 0, sizeof app->stats);
    memset(app->ring_valid, 0, sizeof app->ring_valid);
    memset(app->rx_valid, 0, sizeof app->rx_valid);
    app->next_seq = first_seq;
    app->have_last = 0;
    app->gap = 0;
    app->ahead_since_sack = 0;
}

int gfopt_app_init(gfopt_app_t *app, const gfopt_config_t *config, const uint8_t *layout_hash,
                   uint8_t n_chips)
{
    if (config == NULL || config->n_sensors > GFOPT_APP_MAX_SENSORS ||
        gfopt_estimator_init(&app->est, config, NULL) != 0) {
        return -1;
    }
    gfopt_decoder_init(&app->dec);
    app->layout_hash = layout_hash;
    app->sensor_seq = 0;
    app->n_chips = n_chips;
    app->all_chips = (uint8_t)(n_chips >= 8u ? 0xFFu : (1u << n_chips) - 1u);
    reset_fil(app, 0);
    app->mode = GFOPT_MODE_FIL;
    if (board_chip_count() > 0 && board_chips_present() == app->all_chips) {
        app->mode = GFOPT_MODE_SENSORS;
    }
    return 0;
}

uint8_t gfopt_app_process(gfopt_app_t *app, const int16_t *counts, uint8_t chips,
                          gfopt_output_t *out)
{
    const uint16_t n = app->est.config->n_sensors;
    uint8_t flags = 0;
    uint16_t i, j;
    app->stats.samples++;
    if ((chips & app->all_chips) != app->all_chips) {
        app->stats.missing++;
        if (app->have_last && app->gap < 0xFFFFu) {
            app->gap++;
        }
        return GFOPT_EST_MISSING;
    }
    if (app->have_last && app->gap > GFOPT_APP_MAX_GAP) {
        float w[3];
        for (i = 0; i < 3; ++i) {
            w[i] = out->w[i];
        }
        gfopt_estimator_reset(&app->est, w);
        app->stats.restarts++;
        flags |= GFOPT_EST_RESTART;
    } else if (app->have_last) {
        /* One step of h per sample period across the gap, counts linear in t. */
        const int32_t steps = (int32_t)app->gap + 1;
        for (j = 1; j <= app->gap; ++j) {
            int16_t mid[GFOPT_APP_MAX_SENSORS];
            gfopt_output_t skipped;
            for (i = 0; i < n; ++i) {
                const int32_t d = (int32_t)counts[i] - app->last_counts[i];
                mid[i] = (int16_t)(app->last_counts[i] + d * (int32_t)j / steps);
            }
            gfopt_estimator_update_counts(&app->est, mid, &skipped);
        }
    }
    gfopt_estimator_update_counts(&app->est, counts, out);
    memcpy(app->last_counts, counts, (size_t)n * sizeof counts[0]);
    app->have_last = 1;
    app->gap = 0;
    return flags;
}

/* Process sample next_seq and answer it; keep its estimate for resends. */
static void process_next(gfopt_app_t *app, const int16_t *counts, uint8_t chips)
{
    const uint16_t seq = app->next_seq;
    const unsigned slot = seq & (GFOPT_APP_RING - 1u);
    /* A missing sample keeps the previous output in the slot: the restart
     * policy starts from the last rate. */
    app->ring[slot] = app->ring[(uint16_t)(seq - 1u) & (GFOPT_APP_RING - 1u)];
    app->ring_flags[slot] = gfopt_app_process(app, counts, chips, &app->ring[slot]);
    app->ring_seq[slot] = seq;
    app->ring_valid[slot] = 1;
    app->next_seq++;
#ifdef GFOPT_TEST_STALL_AT
    {   /* test builds: the main loop stalls at this sample unless the watchdog
         * reset the board (it must, and the host must say so) */
        gfopt_reset_info_t why;
        board_reset_info(&why);
        if (seq == GFOPT_TEST_STALL_AT && !(why.cause & GFOPT_RESET_WATCHDOG)) {
            volatile int spin = 1;
            while (spin) {
            }
        }
    }
#endif
    send_estimate(seq, app->ring_flags[slot], &app->ring[slot]);
}

static void on_sample(gfopt_app_t *app, const gfopt_frame_t *f)
{
    const uint16_t n = app->est.config->n_sensors;
    const uint16_t ahead = (uint16_t)(f->seq - app->next_seq);
    int16_t counts[GFOPT_APP_MAX_SENSORS];
    uint16_t i;
    if (f->payload_len != 1u + 2u * n) {
        app->stats.good--;
        app->stats.bad++;
        return;
    }
    for (i = 0; i < n; ++i) {
        counts[i] = gfopt_get_i16(f->payload + 1u + 2u * i);
    }
    if (ahead == 0) {
        app->ahead_since_sack = 0;
        process_next(app, counts, f->payload[0]);
        /* Then every kept sample that is now next in line. */
        for (;;) {
            const unsigned slot = app->next_seq & (GFOPT_APP_RX_WINDOW - 1u);
            if (!app->rx_valid[slot] || app->rx_seq[slot] != app->next_seq) {
                break;
            }
            app->rx_valid[slot] = 0;
            process_next(app, app->rx_counts[slot], app->rx_chips[slot]);
            progress();
        }
    } else if (ahead < GFOPT_APP_RX_WINDOW) {
        const unsigned slot = f->seq & (GFOPT_APP_RX_WINDOW - 1u);
        /* A SACK when this sample opens a new gap (or is the first kept), and
         * every GFOPT_APP_SACK_EVERY samples kept in sequence after it. */
        int report = 1;
        if (app->rx_valid[slot] && app->rx_seq[slot] == f->seq) {
            app->stats.duplicates++;
        } else {
            memcpy(app->rx_counts[slot], counts, (size_t)n * sizeof counts[0]);
            app->rx_chips[slot] = f->payload[0];
            app->rx_seq[slot] = f->seq;
            app->rx_valid[slot] = 1;
            app->stats.out_of_order++;
            if (app->ahead_since_sack > 0 && f->seq == (uint16_t)(app->highest_kept + 1u) &&
                app->ahead_since_sack < GFOPT_APP_SACK_EVERY) {
                report = 0;
            }
            app->highest_kept = f->seq;
            app->ahead_since_sack = report ? 1u : (uint8_t)(app->ahead_since_sack + 1u);
        }
        if (report) {
            send_sack(app, GFOPT_SACK_AHEAD, f->seq);
        }
    } else if (ahead >= 0x8000u) {
        /* Processed already: its estimate was lost, answer from the ring. */
        const unsigned slot = f->seq & (GFOPT_APP_RING - 1u);
        app->stats.duplicates++;
        if (app->ring_valid[slot] && app->ring_seq[slot] == f->seq) {
            app->stats.resent++;
            send_estimate(f->seq, app->ring_flags[slot], &app->ring[slot]);
        } else {
            send_sack(app, GFOPT_SACK_AHEAD, f->seq);
        }
    } else {
        send_sack(app, GFOPT_SACK_AHEAD, f->seq); /* beyond the window: not kept */
    }
}

/* EST_REQ (since version 3): first u16, also u32: resend estimate `first` and
 * `first + 1 + i` for each bit i of `also`, those the ring still holds of the
 * samples processed; nothing else. An empty EST_REQ is a probe: the SACKs
 * alone answer it. */
static void on_estimate_request(gfopt_app_t *app, const gfopt_frame_t *f)
{
    uint32_t also;
    uint16_t seq;
    unsigned off;
    if (f->payload_len != 6u && f->payload_len != 0u) {
        app->stats.good--;
        app->stats.bad++;
        return;
    }
    seq = f->payload_len ? gfopt_get_u16(f->payload) : app->next_seq;
    also = f->payload_len ? gfopt_get_u32(f->payload + 2) : 0u;
    for (off = 0; off <= 32u; ++off, ++seq) {
        const unsigned slot = seq & (GFOPT_APP_RING - 1u);
        const uint16_t behind = (uint16_t)(app->next_seq - seq);
        if (off > 0u && !((also >> (off - 1u)) & 1u)) {
            continue;
        }
        if (behind != 0u && behind <= GFOPT_APP_RING && app->ring_valid[slot] &&
            app->ring_seq[slot] == seq) {
            app->stats.resent++;
            send_estimate(seq, app->ring_flags[slot], &app->ring[slot]);
            progress();
        }
    }
    /* Twice: the host waits on this answer when it can send nothing else, and
     * a lost answer would cost it a timeout. */
    send_sack(app, GFOPT_SACK_REQUEST, f->seq);
    send_sack(app, GFOPT_SACK_REQUEST, f->seq);
}

/* A frame whose payload length is not one the message has is malformed. */
static int malformed(gfopt_app_t *app)
{
    app->stats.good--;
    app->stats.bad++;
    return 1;
}

static void on_hello(gfopt_app_t *app, const gfopt_frame_t *f)
{
    uint8_t payload[HELLO_PAYLOAD];
    gfopt_reset_info_t reset;
    if (f->payload_len != 0u && f->payload_len != 2u) {
        (void)malformed(app); /* (one byte longer: a corrupt frame that passed the CRC) */
        return;
    }
    /* A hello without payload comes from a version-1 host. */
    const uint8_t lo = f->payload_len >= 2u ? f->payload[0] : 1u;
    const uint8_t hi = f->payload_len >= 2u ? f->payload[1] : 1u;
    const uint8_t top = hi < GFOPT_PROTOCOL_VERSION ? hi : (uint8_t)GFOPT_PROTOCOL_VERSION;
    const int common = top >= lo && top >= GFOPT_PROTOCOL_VERSION_MIN;
    if (common) {
        app->mode = GFOPT_MODE_FIL;
    }
    board_reset_info(&reset);
    /* No common version: byte 0 is the board's own, which the host refuses. */
    payload[0] = common ? top : (uint8_t)GFOPT_PROTOCOL_VERSION;
    payload[1] = (uint8_t)app->est.config->n_sensors;
    payload[2] = app->mode;
    payload[3] = board_id();
    gfopt_put_f32(payload + 4, app->est.config->sample_rate_hz);
    memcpy(payload + 8, app->layout_hash, 8);
    payload[16] = (uint8_t)GFOPT_APP_RX_WINDOW;
    payload[17] = (uint8_t)GFOPT_PROTOCOL_VERSION_MIN;
    payload[18] = (uint8_t)GFOPT_PROTOCOL_VERSION;
    payload[19] = board_chip_count();
    payload[20] = board_chips_present();
    payload[21] = reset.cause;
    payload[22] = reset.fault;
    gfopt_put_u32(payload + 23, reset.fault_pc);
    gfopt_layout_calibration_digest(payload + 27); /* version 4 */
    send(GFOPT_MSG_HELLO_REPLY, f->seq, payload, sizeof payload);
}

static void on_reset(gfopt_app_t *app, const gfopt_frame_t *f)
{
    uint8_t status = GFOPT_ACK_DONE;
    /* Exactly the mode byte: an empty RESET made one byte longer by a corrupt
     * delimiter (the CRC's high byte as payload) must not pass for a mode. */
    if (f->payload_len != 1u || f->payload[0] > GFOPT_MODE_FIL) {
        (void)malformed(app);
        return;
    }
    if (f->payload[0] == GFOPT_MODE_SENSORS) {
        if (board_chip_count() == 0 || board_chips_present() != app->all_chips) {
            status = GFOPT_ACK_NO_SENSORS; /* refused: the mode stays as it was */
        } else {
            reset_fil(app, f->seq);
            app->sensor_seq = f->seq;
            app->mode = GFOPT_MODE_SENSORS;
        }
    } else {
        reset_fil(app, f->seq);
        app->mode = GFOPT_MODE_FIL;
    }
    send(GFOPT_MSG_ACK, f->seq, &status, 1);
}

static void on_stats_request(gfopt_app_t *app, const gfopt_frame_t *f)
{
    uint8_t payload[4u * STATS_LINK_WORDS + 1u + STATS_MAX_CHIPS * STATS_CHIP_BYTES];
    const uint32_t link[STATS_LINK_WORDS] = {
        app->stats.good,    app->stats.bad,        app->stats.resent,  app->stats.out_of_order,
        app->stats.samples, app->stats.duplicates, app->stats.missing, app->stats.restarts,
        board_sample_overruns(), /* version 4 */
    };
    unsigned i, chips = board_chip_count();
    uint8_t *p = payload + 4u * STATS_LINK_WORDS + 1u;
    if (f->payload_len != 0u) {
        (void)malformed(app);
        return;
    }
    if (chips > STATS_MAX_CHIPS) {
        chips = STATS_MAX_CHIPS;
    }
    for (i = 0; i < STATS_LINK_WORDS; ++i) {
        gfopt_put_u32(payload + 4u * i, link[i]);
    }
    payload[4u * STATS_LINK_WORDS] = (uint8_t)chips;
    for (i = 0; i < chips; ++i, p += STATS_CHIP_BYTES) {
        const gfopt_chip_stats_t *c = board_chip_stats(i);
        gfopt_put_u32(p, c->errors);
        gfopt_put_u32(p + 4, c->duplicates);
        gfopt_put_u32(p + 8, c->skips);
        gfopt_put_u32(p + 12, c->recoveries);
        p[16] = c->last_error;
    }
    send(GFOPT_MSG_STATS, f->seq, payload, (size_t)(p - payload));
}

static void on_frame(gfopt_app_t *app, const gfopt_frame_t *f)
{
    app->stats.good++;
    switch (f->type) {
    case GFOPT_MSG_SAMPLE:
        if (app->mode == GFOPT_MODE_FIL) {
            on_sample(app, f);
        }
        break;
    case GFOPT_MSG_EST_REQ:
        if (app->mode == GFOPT_MODE_FIL) {
            on_estimate_request(app, f);
        }
        break;
    case GFOPT_MSG_HELLO:
        on_hello(app, f);
        break;
    case GFOPT_MSG_RESET:
        on_reset(app, f);
        break;
    case GFOPT_MSG_STATS_REQ:
        on_stats_request(app, f);
        break;
#ifdef GFOPT_TEST_HOOKS
    case GFOPT_MSG_TEST_FAULT: /* test builds only: execute an undefined instruction */
        __asm volatile("udf #0");
        break;
#endif
    default:
        app->stats.good--;
        app->stats.bad++;
        break;
    }
}

void gfopt_app_byte(gfopt_app_t *app, uint8_t byte)
{
    int r = gfopt_decoder_push(&app->dec, byte, &app->frame);
    if (r == GFOPT_DECODE_FRAME) {
        on_frame(app, &app->frame);
    } else if (r == GFOPT_DECODE_CORRUPT) {
        app->stats.bad++;
    }
}

static void sensor_sample(gfopt_app_t *app)
{
    int16_t counts[GFOPT_APP_MAX_SENSORS];
    uint8_t payload[1u + 2u * GFOPT_APP_MAX_SENSORS];
    static gfopt_output_t out; /* the last output: a restart starts from its rate */
    uint16_t i, n = app->est.config->n_sensors;
    uint8_t chips, flags;
    memcpy(counts, app->last_counts, sizeof counts);
    chips = board_read_sensors(counts);
    flags = gfopt_app_process(app, counts, chips, &out);
    payload[0] = chips;
    for (i = 0; i < n; ++i) {
        gfopt_put_u16(payload + 1u + 2u * i, (uint16_t)counts[i]);
    }
    send(GFOPT_MSG_MEASURED, app->sensor_seq, payload, 1u + 2u * n);
    send_estimate(app->sensor_seq, flags, &out);
    app->sensor_seq++;
}

void gfopt_app_poll(gfopt_app_t *app)
{
    int byte;
    int busy = 0;
    unsigned n;
    /* Bounded work per pass: the ring need not be empty for the watchdog to be fed. */
    for (n = 0; n < GFOPT_APP_POLL_BYTES && (byte = board_read_byte()) >= 0; ++n) {
        gfopt_app_byte(app, (uint8_t)byte);
        busy = 1;
    }
    if (board_sample_due() && app->mode == GFOPT_MODE_SENSORS) {
        sensor_sample(app);
        busy = 1;
    }
    board_watchdog_feed();
    if (!busy) {
        board_idle();
    }
}
