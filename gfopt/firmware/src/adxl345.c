/* ADXL345 driver (see adxl345.h). */
#include "adxl345.h"

#define FORMAT (ADXL345_FORMAT_FULL_RES | ADXL345_FORMAT_RANGE_16G)
#define BURST_LEN 8u /* INT_SOURCE, DATA_FORMAT, DATAX0..DATAZ1 */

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

static int put(const adxl345_t *dev, uint8_t reg, uint8_t value)
{
    return dev->bus->write(dev->bus->ctx, dev->addr, reg, value);
}

int adxl345_init(const adxl345_t *dev)
{
    uint8_t id = 0;
    unsigned i;
    int r = dev->bus->read(dev->bus->ctx, dev->addr, ADXL345_REG_DEVID, &id, 1);
    if (r != 0) return r;
    if (id != ADXL345_DEVID) return ADXL345_ERR_DEVID;
    if ((r = put(dev, ADXL345_REG_POWER_CTL, 0u)) != 0) return r; /* standby while set up */
    if ((r = put(dev, ADXL345_REG_BW_RATE, dev->rate_code & ADXL345_BW_RATE_CODE_MASK)) != 0)
        return r;
    if ((r = put(dev, ADXL345_REG_DATA_FORMAT, FORMAT)) != 0) return r;
    if ((r = put(dev, ADXL345_REG_FIFO_CTL, ADXL345_FIFO_BYPASS)) != 0) return r;
    if ((r = put(dev, ADXL345_REG_INT_MAP, 0u)) != 0) return r;
    if ((r = put(dev, ADXL345_REG_INT_ENABLE, ADXL345_INT_DATA_READY)) != 0) return r;
    for (i = 0; i < 3u; ++i) {
        if ((r = put(dev, (uint8_t)(ADXL345_REG_OFSX + i), (uint8_t)dev->offset[i])) != 0) return r;
    }
    return put(dev, ADXL345_REG_POWER_CTL, ADXL345_POWER_MEASURE);
}

int adxl345_read(const adxl345_t *dev, adxl345_sample_t *out)
{
    uint8_t raw[BURST_LEN];
    int i, r = dev->bus->read(dev->bus->ctx, dev->addr, ADXL345_REG_INT_SOURCE, raw, BURST_LEN);
    if (r != 0) return r;
    if (raw[1] != FORMAT) return ADXL345_ERR_CONFIG;
    out->fresh = (raw[0] & ADXL345_INT_DATA_READY) != 0;
    out->overrun = (raw[0] & ADXL345_INT_OVERRUN) != 0;
    for (i = 0; i < 3; ++i) {
        uint16_t v = (uint16_t)(raw[2 + 2 * i] | ((uint16_t)raw[3 + 2 * i] << 8));
        out->xyz[i] = (int16_t)(v >= 0x8000u ? (int32_t)v - 65536 : (int32_t)v);
    }
    return 0;
}
