/* The thin layer each board provides to the portable firmware (gfopt_app.c). */
#ifndef GFOPT_BOARD_H
#define GFOPT_BOARD_H

#include <stddef.h>
#include <stdint.h>

/* Clocks, UART (and sensors and timer where the board has them). */
void board_init(void);
/* One received byte, or -1 when none is waiting. */
int board_read_byte(void);
/* Send len bytes (blocks until they are queued). */
void board_write(const uint8_t *data, size_t len);
/* GFOPT_BOARD_HOST, GFOPT_BOARD_QEMU or GFOPT_BOARD_LPC1768. */
uint8_t board_id(void);
/* Nonzero when the board has its own accelerometers (sensor mode possible). */
int board_has_sensors(void);
/* Nonzero once per sample-timer period (clears itself). */
int board_sample_due(void);
/* Read every chip; counts[i] = sign * register of signal i, layout order. 0 on success. */
int board_read_sensors(int16_t *counts);
/* Called when the main loop has nothing to do (may sleep until an interrupt). */
void board_idle(void);

#endif /* GFOPT_BOARD_H */
