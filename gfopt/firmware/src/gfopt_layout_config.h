/* The generated layout header (gfopt_layout.h) as an estimator configuration. */
#ifndef GFOPT_LAYOUT_CONFIG_H
#define GFOPT_LAYOUT_CONFIG_H

#include <stdint.h>

#include "gfopt_estimator.h"

extern const gfopt_config_t gfopt_layout_config;
/* First 8 bytes of the geometry hash, sent in the hello reply. */
extern const uint8_t gfopt_layout_hash[8];
/* ADXL345 chips the layout uses (GFOPT_NUM_CHIPS). */
extern const uint8_t gfopt_layout_chips;
/* Raw registers raw[chip][axis] to signals in layout order through the chip map
 * (counts[i] = sign * register); signals of chips not in `read` are left as
 * they were. Returns `read`. */
uint8_t gfopt_layout_map_counts(const int16_t (*raw)[3], uint8_t read, int16_t *counts);

#endif
