/* ADXL345 triaxial accelerometer (datasheet register map), behind a small bus
 * interface so that the same driver runs on the LPC1768's I2C, on the QEMU
 * board's model and on the host against a register-level model. */
#ifndef ADXL345_H
#define ADXL345_H

#include <stddef.h>
#include <stdint.h>

#define ADXL345_ADDR_LOW 0x53u  /* ALT ADDRESS pin low */
#define ADXL345_ADDR_HIGH 0x1Du /* ALT ADDRESS pin high */

/* Registers */
#define ADXL345_REG_DEVID 0x00u
#define ADXL345_REG_OFSX 0x1Eu /* OFSY 0x1F, OFSZ 0x20 */
#define ADXL345_REG_BW_RATE 0x2Cu
#define ADXL345_REG_POWER_CTL 0x2Du
#define ADXL345_REG_INT_ENABLE 0x2Eu
#define ADXL345_REG_INT_MAP 0x2Fu
#define ADXL345_REG_INT_SOURCE 0x30u
#define ADXL345_REG_DATA_FORMAT 0x31u
#define ADXL345_REG_DATAX0 0x32u
#define ADXL345_REG_FIFO_CTL 0x38u

#define ADXL345_DEVID 0xE5u
#define ADXL345_POWER_MEASURE (1u << 3)
#define ADXL345_FORMAT_FULL_RES (1u << 3)
#define ADXL345_FORMAT_RANGE_16G 3u
#define ADXL345_INT_DATA_READY (1u << 7)
#define ADXL345_INT_OVERRUN (1u << 0)
#define ADXL345_FIFO_BYPASS 0u
#define ADXL345_BW_RATE_CODE_MASK 0x0Fu

/* Driver errors (bus errors are the bus's own negative codes, above -16). */
#define ADXL345_ERR_DEVID (-16)  /* DEVID is not 0xE5 */
#define ADXL345_ERR_CONFIG (-17) /* DATA_FORMAT read back wrong: the chip lost its set-up */

/* Read `len` registers from `reg` on, or write one; 0 or a negative bus error. */
typedef struct {
    int (*read)(void *ctx, uint8_t addr, uint8_t reg, uint8_t *data, size_t len);
    int (*write)(void *ctx, uint8_t addr, uint8_t reg, uint8_t value);
    void *ctx;
} adxl345_bus_t;

typedef struct {
    const adxl345_bus_t *bus;
    uint8_t addr;
    uint8_t rate_code;  /* BW_RATE rate code */
    int8_t offset[3];   /* OFSX..OFSZ, 15.6 mg per LSB */
} adxl345_t;

/* A reading: raw counts and what INT_SOURCE said about them. */
typedef struct {
    int16_t xyz[3];    /* 3.9 mg/LSB, full resolution */
    uint8_t fresh;     /* DATA_READY was set: a sample not read before */
    uint8_t overrun;   /* OVERRUN was set: a sample was replaced unread */
} adxl345_sample_t;

/* Check DEVID and configure every register the firmware relies on (an MCU
 * reset does not reset the chip): standby, BW_RATE, DATA_FORMAT full
 * resolution +-16 g, FIFO_CTL bypass, INT_MAP (all on INT1), INT_ENABLE
 * DATA_READY, OFSX..OFSZ, then measure. 0, a bus error or ADXL345_ERR_DEVID. */
int adxl345_init(const adxl345_t *dev);
/* One burst of INT_SOURCE..DATAZ1 (0x30-0x37): data, DATA_READY and OVERRUN,
 * with DATA_FORMAT checked. 0, a bus error or ADXL345_ERR_CONFIG. */
int adxl345_read(const adxl345_t *dev, adxl345_sample_t *out);
/* BW_RATE code for a rate in Hz (0.1 Hz * 2^code, rounded to the nearest). */
uint8_t adxl345_rate_code(float rate_hz);

#endif
