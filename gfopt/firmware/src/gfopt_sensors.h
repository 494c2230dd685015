/* The chips of a board: initialisation, reads with recovery, per-chip counters.
 *
 * Chip k is an ADXL345 on bus k / 2 at 0x53 (k even) or 0x1D (k odd). A chip
 * whose read fails is re-initialised before its next read (after a timeout or
 * bus error the bus driver has already cleared the bus), and counted. */
#ifndef GFOPT_SENSORS_H
#define GFOPT_SENSORS_H

#include <stdint.h>

#include "adxl345.h"
#include "gfopt_board.h"

typedef struct {
    adxl345_t dev[GFOPT_MAX_CHIPS];
    gfopt_chip_stats_t stats[GFOPT_MAX_CHIPS];
    uint8_t n_chips;
    uint8_t present;    /* chips that answered (DEVID 0xE5) at init */
    uint8_t configured; /* chips whose set-up is known good */
    uint32_t (*micros)(void); /* a microsecond clock, or NULL: no wait for DATA_READY */
    uint32_t wait_us;         /* longest wait for a chip's next sample */
} gfopt_sensors_t;

/* buses[k / 2] is chip k's bus. Returns the bitmap of chips present. */
uint8_t gfopt_sensors_init(gfopt_sensors_t *s, unsigned n_chips, const adxl345_bus_t *buses,
                           uint8_t rate_code);
/* Follow the chips' own sample clock: a chip whose DATA_READY is still clear
 * is read again until it is set, for at most wait_us (a sample read late
 * instead of twice). Without this a read without new data is only counted. */
void gfopt_sensors_sync(gfopt_sensors_t *s, uint32_t (*micros)(void), uint32_t wait_us);
/* Read every chip into raw[chip]; returns the bitmap of chips read. */
uint8_t gfopt_sensors_read(gfopt_sensors_t *s, int16_t raw[][3]);

#endif
