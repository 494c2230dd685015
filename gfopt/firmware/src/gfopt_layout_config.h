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

#endif
