/* Polled I2C master on the LPC1768's I2C1 (P0.0 SDA, P0.1 SCL) and I2C2
 * (P0.10 SDA, P0.11 SCL), 400 kHz. Every wait is bounded: a missing or stuck
 * device gives an error, never a hang. */
#ifndef LPC1768_I2C_H
#define LPC1768_I2C_H

#include <stddef.h>
#include <stdint.h>

void lpc_i2c_init(unsigned bus);
/* 0 on success, -1 on a NACK, a bus error or a timeout. */
int lpc_i2c_write_reg(unsigned bus, uint8_t addr, uint8_t reg, uint8_t value);
int lpc_i2c_read_regs(unsigned bus, uint8_t addr, uint8_t reg, uint8_t *data, size_t len);

#endif
