/* Polled I2C master on the LPC1768's I2C1 (P0.0 SDA, P0.1 SCL) and I2C2
 * (P0.10 SDA, P0.11 SCL), 400 kHz.
 *
 * Every wait is timed with TIMER1 (lpc1768_time.h) and bounded by
 * LPC_I2C_TIMEOUT_US. After a timeout or a bus error the driver clears the bus
 * itself: it takes the pins as GPIO, clocks SCL up to 9 times while a device
 * holds SDA low, sends a STOP and re-initialises the peripheral; the caller
 * then re-initialises its devices (they may have been reset). */
#ifndef LPC1768_I2C_H
#define LPC1768_I2C_H

#include <stddef.h>
#include <stdint.h>

/* Longest wait for one bus event (a byte takes 22.5 us at 400 kHz). */
#define LPC_I2C_TIMEOUT_US 1000u

/* Results (0 on success); each failure has its own code. */
#define LPC_I2C_OK 0
#define LPC_I2C_ERR_ADDR_NACK (-1)   /* no device acknowledged its address */
#define LPC_I2C_ERR_DATA_NACK (-2)   /* the device refused a data byte */
#define LPC_I2C_ERR_TIMEOUT (-3)     /* no bus event within LPC_I2C_TIMEOUT_US */
#define LPC_I2C_ERR_BUS (-4)         /* bus error (illegal START/STOP) */
#define LPC_I2C_ERR_ARBITRATION (-5) /* arbitration lost */
#define LPC_I2C_ERR_STATE (-6)       /* any other unexpected status */
#define LPC_I2C_ERR_STUCK (-7)       /* SDA still low after 9 clocks */

/* Power, pins and 400 kHz; clears the bus first. 0 or LPC_I2C_ERR_STUCK. */
int lpc_i2c_init(unsigned bus);
/* The bus clear: GPIO clocks while SDA is low, STOP, peripheral re-initialised. */
int lpc_i2c_recover(unsigned bus);
int lpc_i2c_write_reg(unsigned bus, uint8_t addr, uint8_t reg, uint8_t value);
int lpc_i2c_read_regs(unsigned bus, uint8_t addr, uint8_t reg, uint8_t *data, size_t len);

#endif
