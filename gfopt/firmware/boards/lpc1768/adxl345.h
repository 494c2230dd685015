/* ADXL345 triaxial accelerometer over I2C: full resolution, +-16 g, 100 Hz. */
#ifndef ADXL345_H
#define ADXL345_H

#include <stdint.h>

#define ADXL345_ADDR_LOW 0x53u  /* ALT ADDRESS pin low */
#define ADXL345_ADDR_HIGH 0x1Du /* ALT ADDRESS pin high */

/* Check DEVID and configure; 0 on success, -1 when the chip does not answer
 * or is not an ADXL345. */
int adxl345_init(unsigned bus, uint8_t addr, uint8_t rate_code);
/* Raw X, Y, Z counts (3.9 mg/LSB). 0 on success. */
int adxl345_read(unsigned bus, uint8_t addr, int16_t xyz[3]);
/* BW_RATE code for a rate in Hz (0.1 Hz * 2^code, rounded to the nearest). */
uint8_t adxl345_rate_code(float rate_hz);

#endif
