/* Board functions shared by the boards with chips (see gfopt_sensor_board.h). */
#include "gfopt_sensor_board.h"

#include "gfopt_board.h"
#include "gfopt_layout_config.h"

gfopt_sensors_t gfopt_board_sensors;
volatile uint8_t gfopt_board_sample_due;
volatile uint32_t gfopt_board_sample_overruns;

uint8_t board_chip_count(void) { return gfopt_board_sensors.n_chips; }
uint8_t board_chips_present(void) { return gfopt_board_sensors.present; }

const gfopt_chip_stats_t *board_chip_stats(unsigned chip)
{
    return &gfopt_board_sensors.stats[chip];
}

uint32_t board_sample_overruns(void) { return gfopt_board_sample_overruns; }

int board_sample_due(void)
{
    if (gfopt_board_sample_due) {
        gfopt_board_sample_due = 0u;
        return 1;
    }
    return 0;
}

uint8_t board_read_sensors(int16_t *counts)
{
    int16_t raw[GFOPT_MAX_CHIPS][3];
    return gfopt_layout_map_counts((const int16_t(*)[3])raw,
                                   gfopt_sensors_read(&gfopt_board_sensors, raw), counts);
}
