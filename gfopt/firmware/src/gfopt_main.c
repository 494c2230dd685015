/* Firmware entry point shared by every board: the layout's coefficients from
 * the generated header, then the portable main loop. */
#include "gfopt_app.h"
#include "gfopt_board.h"
#include "gfopt_layout.h"

#ifndef GFOPT_HAVE_FIXED_POINT
#error "build the header with fixed_point=True: the firmware uses gfopt_estimator_counts_q"
#endif

static const gfopt_config_t layout_config = {
    GFOPT_NUM_SENSORS,
    GFOPT_SAMPLE_RATE_HZ,
    &gfopt_estimator[0][0],
    &gfopt_centripetal[0][0],
    &gfopt_estimator_counts_q[0][0],
    GFOPT_ESTIMATOR_COUNTS_Q_FRAC_BITS,
    GFOPT_COUNT_TO_MPS2,
};

static const uint8_t layout_hash[8] = GFOPT_GEOMETRY_HASH_BYTES;

static gfopt_app_t app;

int main(void)
{
    board_init();
    if (gfopt_app_init(&app, &layout_config, layout_hash) != 0) {
        for (;;) {
            board_idle();
        }
    }
    for (;;) {
        gfopt_app_poll(&app);
    }
}
