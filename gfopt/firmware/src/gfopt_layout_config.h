/* The generated layout header (gfopt_layout.h) as an estimator configuration. */
#ifndef GFOPT_LAYOUT_CONFIG_H
#define GFOPT_LAYOUT_CONFIG_H

#include <stdint.h>

#include "gfopt_estimator.h"

extern const gfopt_config_t gfopt_layout_config;
/* First 8 bytes of the geometry hash, sent in the hello reply. */
extern const uint8_t gfopt_layout_hash[8];
/* The calibration this build carries, as 8 bytes sent in the hello reply (all
 * zero without one): FNV-1a 64 over its integer tables, little-endian int32 each,
 * gfopt_bias_counts_q, then gfopt_scale_correction_q, then
 * GFOPT_BIAS_COUNTS_Q_FRAC_BITS; the bytes big-endian
 * (gfopt.firmware.calibration_digest computes the same from the header). */
void gfopt_layout_calibration_digest(uint8_t out[8]);
/* ADXL345 chips the layout uses (GFOPT_NUM_CHIPS). */
extern const uint8_t gfopt_layout_chips;
/* Raw registers raw[chip][axis] to signals in layout order through the chip map
 * (counts[i] = sign * register); signals of chips not in `read` are left as
 * they were. Returns `read`. */
uint8_t gfopt_layout_map_counts(const int16_t (*raw)[3], uint8_t read, int16_t *counts);

#endif
