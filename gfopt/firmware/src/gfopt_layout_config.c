/* The layout's coefficients from the generated header, as an estimator configuration. */
#include "gfopt_layout_config.h"

#include "gfopt_layout.h"

#ifndef GFOPT_HAVE_FIXED_POINT
#error "build the header with fixed_point=True: the firmware uses gfopt_estimator_counts_q"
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
};

const uint8_t gfopt_layout_hash[8] = GFOPT_GEOMETRY_HASH_BYTES;

const uint8_t gfopt_layout_chips = GFOPT_NUM_CHIPS;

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
