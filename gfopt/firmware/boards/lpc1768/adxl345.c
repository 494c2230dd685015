/* ADXL345 driver (datasheet register map). */
#include "adxl345.h"

#include "lpc1768_i2c.h"

#define REG_DEVID 0x00u
#define REG_BW_RATE 0x2Cu
#define REG_POWER_CTL 0x2Du
#define REG_DATA_FORMAT 0x31u
#define REG_DATAX0 0x32u
#define DEVID_ADXL345 0xE5u
#define POWER_MEASURE 0x08u
#define FORMAT_FULL_RES 0x08u
#define FORMAT_RANGE_16G 0x03u

uint8_t adxl345_rate_code(float rate_hz)
{
    uint8_t code = 0;
    float rate = 0.1f;
    /* Smallest code whose rate reaches the request (max 3200 Hz, code 15). */
    while (code < 15u && rate * 1.4142f < rate_hz) {
        rate *= 2.0f;
        ++code;
    }
    return code;
}

int adxl345_init(unsigned bus, uint8_t addr, uint8_t rate_code)
{
    uint8_t id = 0;
    if (lpc_i2c_read_regs(bus, addr, REG_DEVID, &id, 1) != 0 || id != DEVID_ADXL345) {
        return -1;
    }
    if (lpc_i2c_write_reg(bus, addr, REG_POWER_CTL, 0u) != 0) return -1; /* standby */
    if (lpc_i2c_write_reg(bus, addr, REG_BW_RATE, rate_code & 0x0Fu) != 0) return -1;
    if (lpc_i2c_write_reg(bus, addr, REG_DATA_FORMAT, FORMAT_FULL_RES | FORMAT_RANGE_16G) != 0)
        return -1;
    return lpc_i2c_write_reg(bus, addr, REG_POWER_CTL, POWER_MEASURE);
}

int adxl345_read(unsigned bus, uint8_t addr, int16_t xyz[3])
{
    uint8_t raw[6];
    int i;
    if (lpc_i2c_read_regs(bus, addr, REG_DATAX0, raw, sizeof raw) != 0) {
        return -1;
    }
    for (i = 0; i < 3; ++i) {
        uint16_t v = (uint16_t)(raw[2 * i] | ((uint16_t)raw[2 * i + 1] << 8));
        xyz[i] = (int16_t)(v >= 0x8000u ? (int32_t)v - 65536 : (int32_t)v);
    }
    return 0;
}
