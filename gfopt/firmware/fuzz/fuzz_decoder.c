/* libFuzzer target for the frame decoder (clang -fsanitize=fuzzer,address,undefined).
 *
 * Any byte stream is pushed through the streaming decoder and, separately,
 * through gfopt_cobs_decode. Checked properties: no out-of-bounds access or
 * undefined behaviour (the sanitizers), decoded payloads within bounds, and
 * every frame the decoder accepts re-encodes to a frame that decodes to the
 * same type, sequence number and payload. */
#include <stdint.h>
#include <stdlib.h>
#include <string.h>

#include "gfopt_protocol.h"

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size);

static void check_roundtrip(const gfopt_frame_t *frame)
{
    uint8_t wire[GFOPT_MAX_WIRE];
    gfopt_decoder_t dec;
    gfopt_frame_t again;
    size_t n, i;
    int found = 0;
    if (frame->payload_len + 3u > GFOPT_MAX_BODY) {
        abort();
    }
    n = gfopt_frame_build(frame->type, frame->seq, frame->payload, frame->payload_len, wire);
    if (n == 0 || n > sizeof wire) {
        abort();
    }
    gfopt_decoder_init(&dec);
    for (i = 0; i < n; ++i) {
        int r = gfopt_decoder_push(&dec, wire[i], &again);
        if (r == GFOPT_DECODE_CORRUPT) abort();
        if (r == GFOPT_DECODE_FRAME) found = 1;
    }
    if (!found || again.type != frame->type || again.seq != frame->seq ||
        again.payload_len != frame->payload_len ||
        memcmp(again.payload, frame->payload, frame->payload_len) != 0) {
        abort();
    }
}

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size)
{
    gfopt_decoder_t dec;
    gfopt_frame_t frame;
    size_t i;
    gfopt_decoder_init(&dec);
    for (i = 0; i < size; ++i) {
        if (gfopt_decoder_push(&dec, data[i], &frame) == GFOPT_DECODE_FRAME) {
            check_roundtrip(&frame);
        }
    }
    if (size > 0) {
        /* An output of any size, allocated exactly, so that AddressSanitizer
         * catches a write past out_size. */
        size_t room = ((size_t)data[0] * 3u) % (size + 2u);
        uint8_t *out = malloc(room > 0 ? room : 1u);
        int n;
        if (out == NULL) abort();
        n = gfopt_cobs_decode(data + 1, size - 1u, out, room);
        if (n > (int)room || n > (int)size) abort();
        free(out);
    }
    return 0;
}
