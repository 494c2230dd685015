/* The board-independent firmware: frame handling, FIL and sensor modes.
 *
 * FIL mode: the host sends SAMPLE frames; the board processes them strictly in
 * sequence order and answers each with an ESTIMATE of the same sequence number
 * (its acknowledgement). A sample seen again is answered from a ring of recent
 * estimates without touching the estimator; a sample ahead of the expected one
 * or a corrupt block gets one NAK naming the expected sequence number, so the
 * host resends from there.
 */
#include "gfopt_app.h"

#include <string.h>

#include "gfopt_board.h"

/* A NAK for the same expected sample is repeated only after this many blocks. */
#define NAK_REPEAT_BLOCKS 16u

static void send(uint8_t type, uint16_t seq, const uint8_t *payload, size_t len)
{
    uint8_t wire[GFOPT_MAX_WIRE];
    size_t n = gfopt_frame_build(type, seq, payload, len, wire);
    board_write(wire, n);
}

static void send_estimate(uint16_t seq, const gfopt_output_t *out)
{
    uint8_t payload[36];
    int i;
    for (i = 0; i < 3; ++i) {
        gfopt_put_f32(payload + 4 * i, out->wdot[i]);
        gfopt_put_f32(payload + 12 + 4 * i, out->w[i]);
        gfopt_put_f32(payload + 24 + 4 * i, out->p[i]);
    }
    send(GFOPT_MSG_ESTIMATE, seq, payload, sizeof payload);
}

static void nak(gfopt_app_t *app, uint8_t reason)
{
    if (app->nak_sent && app->blocks_since_nak < NAK_REPEAT_BLOCKS) {
        return;
    }
    app->nak_sent = 1;
    app->blocks_since_nak = 0;
    send(GFOPT_MSG_NAK, app->next_seq, &reason, 1);
}

static void reset_fil(gfopt_app_t *app, uint16_t first_seq)
{
    unsigned i;
    gfopt_estimator_reset(&app->est, NULL);
    memset(&app->stats, 0, sizeof app->stats);
    for (i = 0; i < GFOPT_APP_RING; ++i) {
        app->ring_valid[i] = 0;
    }
    app->next_seq = first_seq;
    app->nak_sent = 0;
    app->blocks_since_nak = 0;
}

int gfopt_app_init(gfopt_app_t *app, const gfopt_config_t *config, const uint8_t *layout_hash)
{
    if (gfopt_estimator_init(&app->est, config, NULL) != 0) {
        return -1;
    }
    gfopt_decoder_init(&app->dec);
    app->layout_hash = layout_hash;
    app->sensor_seq = 0;
    app->mode = board_has_sensors() ? GFOPT_MODE_SENSORS : GFOPT_MODE_FIL;
    reset_fil(app, 0);
    return 0;
}

static void on_sample(gfopt_app_t *app, const gfopt_frame_t *f)
{
    const uint16_t n = app->est.config->n_sensors;
    uint16_t ahead = (uint16_t)(f->seq - app->next_seq);
    unsigned slot = f->seq & (GFOPT_APP_RING - 1u);
    if (f->payload_len != 2u * n) {
        nak(app, GFOPT_NAK_MALFORMED);
        return;
    }
    if (ahead == 0) {
        int16_t counts[GFOPT_MAX_SENSORS];
        uint16_t i;
        for (i = 0; i < n; ++i) {
            counts[i] = gfopt_get_i16(f->payload + 2u * i);
        }
        gfopt_estimator_update_counts(&app->est, counts, &app->ring[slot]);
        app->ring_seq[slot] = f->seq;
        app->ring_valid[slot] = 1;
        app->stats.samples++;
        app->next_seq++;
        app->nak_sent = 0;
        send_estimate(f->seq, &app->ring[slot]);
    } else if (ahead >= 0x8000u) {
        if (app->ring_valid[slot] && app->ring_seq[slot] == f->seq) {
            app->stats.resent++;
            send_estimate(f->seq, &app->ring[slot]);
        } else {
            nak(app, GFOPT_NAK_SEQUENCE); /* older than the ring: cannot be answered */
        }
    } else {
        app->stats.out_of_order++;
        nak(app, GFOPT_NAK_SEQUENCE);
    }
}

static void on_frame(gfopt_app_t *app, const gfopt_frame_t *f)
{
    uint8_t payload[20];
    app->stats.good++;
    switch (f->type) {
    case GFOPT_MSG_SAMPLE:
        if (app->mode == GFOPT_MODE_FIL) {
            on_sample(app, f);
        }
        break;
    case GFOPT_MSG_HELLO:
        app->mode = GFOPT_MODE_FIL;
        payload[0] = GFOPT_PROTOCOL_VERSION;
        payload[1] = (uint8_t)app->est.config->n_sensors;
        payload[2] = app->mode;
        payload[3] = board_id();
        gfopt_put_f32(payload + 4, app->est.config->sample_rate_hz);
        memcpy(payload + 8, app->layout_hash, 8);
        payload[16] = (uint8_t)GFOPT_APP_RING;
        send(GFOPT_MSG_HELLO_REPLY, f->seq, payload, 17);
        break;
    case GFOPT_MSG_RESET:
        /* Optional payload byte: the mode to run in afterwards. */
        if (f->payload_len >= 1 && f->payload[0] == GFOPT_MODE_SENSORS && board_has_sensors()) {
            app->mode = GFOPT_MODE_SENSORS;
        } else {
            app->mode = GFOPT_MODE_FIL;
        }
        reset_fil(app, f->seq);
        send(GFOPT_MSG_ACK, f->seq, NULL, 0);
        break;
    case GFOPT_MSG_STATS_REQ:
        gfopt_put_u32(payload, app->stats.good);
        gfopt_put_u32(payload + 4, app->stats.bad);
        gfopt_put_u32(payload + 8, app->stats.resent);
        gfopt_put_u32(payload + 12, app->stats.out_of_order);
        gfopt_put_u32(payload + 16, app->stats.samples);
        send(GFOPT_MSG_STATS, f->seq, payload, 20);
        break;
    default:
        app->stats.good--;
        app->stats.bad++;
        nak(app, GFOPT_NAK_MALFORMED);
        break;
    }
}

void gfopt_app_byte(gfopt_app_t *app, uint8_t byte)
{
    int r = gfopt_decoder_push(&app->dec, byte, &app->frame);
    if (r == GFOPT_DECODE_NONE) {
        return;
    }
    if (app->blocks_since_nak < 0xFFFFu) {
        app->blocks_since_nak++;
    }
    if (r == GFOPT_DECODE_FRAME) {
        on_frame(app, &app->frame);
    } else {
        app->stats.bad++;
        if (app->mode == GFOPT_MODE_FIL) {
            nak(app, GFOPT_NAK_CORRUPT);
        }
    }
}

static void sensor_sample(gfopt_app_t *app)
{
    int16_t counts[GFOPT_MAX_SENSORS];
    uint8_t payload[2u * GFOPT_MAX_SENSORS];
    gfopt_output_t out;
    uint16_t i, n = app->est.config->n_sensors;
    if (board_read_sensors(counts) != 0) {
        app->stats.bad++;
        return;
    }
    gfopt_estimator_update_counts(&app->est, counts, &out);
    for (i = 0; i < n; ++i) {
        gfopt_put_u16(payload + 2u * i, (uint16_t)counts[i]);
    }
    send(GFOPT_MSG_MEASURED, app->sensor_seq, payload, 2u * n);
    send_estimate(app->sensor_seq, &out);
    app->stats.samples++;
    app->sensor_seq++;
}

void gfopt_app_poll(gfopt_app_t *app)
{
    int byte;
    int busy = 0;
    while ((byte = board_read_byte()) >= 0) {
        gfopt_app_byte(app, (uint8_t)byte);
        busy = 1;
    }
    if (app->mode == GFOPT_MODE_SENSORS && board_sample_due()) {
        sensor_sample(app);
        busy = 1;
    }
    if (!busy) {
        board_idle();
    }
}
