/* The layout's coefficients from the generated header, as an estimator configuration. */
#include "gfopt_layout_config.h"

#include "gfopt_layout.h"

#ifndef GFOPT_HAVE_FIXED_POINT
#error "build the header with fixed_point=True: the firmware uses gfopt_estimator_counts_q"
#endif
/* The core's configuration has the correction fields exactly when the header has
 * a calibration (the build defines GFOPT_CALIBRATED from the header). */
#if defined(GFOPT_HAVE_CALIBRATION) && !defined(GFOPT_CALIBRATED)
#error "calibrated header: compile with -DGFOPT_CALIBRATED (gfopt.firmware.build does)"
#endif
#if defined(GFOPT_CALIBRATED) && !defined(GFOPT_HAVE_CALIBRATION)
#error "GFOPT_CALIBRATED needs a header made with a calibration"
#endif
#if defined(GFOPT_HAVE_CALIBRATION) && \
    GFOPT_SCALE_CORRECTION_Q_FRAC_BITS != GFOPT_SCALE_CORRECTION_FRAC_BITS
#error "the header's scale corrections are not in the core's Q format"
#endif

const gfopt_config_t gfopt_layout_config = {
    GFOPT_NUM_SENSORS,
    GFOPT_SAMPLE_RATE_HZ,
    &gfopt_estimator[0][0],
    &gfopt_centripetal[0][0],
    &gfopt_estimator_counts_q[0][0],
    GFOPT_ESTIMATOR_COUNTS_Q_FRAC_BITS,
    GFOPT_COUNT_TO_MPS2,
    &gfopt_centripetal_q[0][0],
    GFOPT_CENTRIPETAL_Q_FRAC_BITS,
    GFOPT_FIXED_RATE_FRAC_BITS,
#ifdef GFOPT_HAVE_CALIBRATION
    gfopt_bias_mps2,
    gfopt_scale_correction,
    gfopt_bias_counts_q,
    gfopt_scale_correction_q,
    GFOPT_BIAS_COUNTS_Q_FRAC_BITS,
#endif
};

const uint8_t gfopt_layout_hash[8] = GFOPT_GEOMETRY_HASH_BYTES;

const uint8_t gfopt_layout_chips = GFOPT_NUM_CHIPS;

#ifdef GFOPT_HAVE_CALIBRATION
static uint64_t fnv1a_word(uint64_t h, int32_t value)
{
    const uint32_t v = (uint32_t)value;
    unsigned k;
    for (k = 0; k < 4u; ++k) {
        h ^= (v >> (8u * k)) & 0xFFu;
        h *= 0x100000001B3ull;
    }
    return h;
}
#endif

void gfopt_layout_calibration_digest(uint8_t out[8])
{
    uint64_t h = 0;
    unsigned i;
#ifdef GFOPT_HAVE_CALIBRATION
    h = 0xCBF29CE484222325ull;
    for (i = 0; i < GFOPT_NUM_SENSORS; ++i) {
        h = fnv1a_word(h, gfopt_bias_counts_q[i]);
    }
    for (i = 0; i < GFOPT_NUM_SENSORS; ++i) {
        h = fnv1a_word(h, gfopt_scale_correction_q[i]);
    }
    h = fnv1a_word(h, GFOPT_BIAS_COUNTS_Q_FRAC_BITS);
#endif
    for (i = 0; i < 8u; ++i) {
        out[i] = (uint8_t)(h >> (56u - 8u * i));
    }
}

uint8_t gfopt_layout_map_counts(const int16_t (*raw)[3], uint8_t read, int16_t *counts)
{
    unsigned i;
    for (i = 0; i < GFOPT_NUM_SENSORS; ++i) {
        const gfopt_channel_t *ch = &gfopt_chip_map[i];
        if (read & (1u << ch->chip)) {
            counts[i] = (int16_t)(ch->sign * raw[ch->chip][ch->axis]);
        }
    }
    return read;
}
