/* The gfopt_board.h functions of a board whose chips a gfopt_sensors_t drives
 * (the LPC1768, and QEMU with simulated chips): the board initialises the
 * chips into gfopt_board_sensors and sets gfopt_board_sample_due from its
 * sample timer; gfopt_sensor_board.c does the rest. */
#ifndef GFOPT_SENSOR_BOARD_H
#define GFOPT_SENSOR_BOARD_H

#include <stdint.h>

#include "gfopt_sensors.h"

extern gfopt_sensors_t gfopt_board_sensors;
extern volatile uint8_t gfopt_board_sample_due;
/* Sample periods whose tick came before the previous sample was taken (the
 * work of a period overran it: that sample is lost, and counted here). */
extern volatile uint32_t gfopt_board_sample_overruns;

#endif
