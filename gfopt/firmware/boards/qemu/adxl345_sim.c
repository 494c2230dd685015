/* Simulated ADXL345 chips for the QEMU board (GFOPT_QEMU_SENSORS): register
 * files behind the ADXL345 driver's bus interface, a new sample at every
 * sample tick, and a scripted fault so that a sensor fault travels through the
 * real driver, chip layer and protocol:
 *   chip GFOPT_QEMU_FAULT_CHIP does not acknowledge its address for reads
 *   k with (k mod GFOPT_QEMU_FAULT_PERIOD) in [GFOPT_QEMU_FAULT_FROM,
 *   GFOPT_QEMU_FAULT_TO) (k counts that chip's data reads). */
#include "adxl345_sim.h"

#include <string.h>

#ifndef GFOPT_QEMU_FAULT_CHIP
#define GFOPT_QEMU_FAULT_CHIP 255u
#endif
#ifndef GFOPT_QEMU_FAULT_PERIOD
#define GFOPT_QEMU_FAULT_PERIOD 50u
#endif
#ifndef GFOPT_QEMU_FAULT_FROM
#define GFOPT_QEMU_FAULT_FROM 20u
#endif
#ifndef GFOPT_QEMU_FAULT_TO
#define GFOPT_QEMU_FAULT_TO 30u
#endif

/* The address-NACK code of the LPC1768 I2C driver (lpc1768_i2c.h). */
#define SIM_ERR_ADDR_NACK (-1)

typedef struct {
    uint8_t regs[64];
    uint8_t data_ready, overrun;
    uint32_t data_reads;
} sim_chip_t;

static sim_chip_t chips[ADXL345_SIM_CHIPS];
static uint32_t ticks;

static sim_chip_t *chip_of(void *ctx, uint8_t addr)
{
    const unsigned bus = (unsigned)(uintptr_t)ctx;
    return &chips[2u * bus + (addr == ADXL345_ADDR_HIGH ? 1u : 0u)];
}

static int sim_read(void *ctx, uint8_t addr, uint8_t reg, uint8_t *data, size_t len)
{
    sim_chip_t *c = chip_of(ctx, addr);
    const unsigned index = (unsigned)(c - chips);
    size_t i;
    if (reg == ADXL345_REG_INT_SOURCE) {
        const uint32_t k = c->data_reads++ % GFOPT_QEMU_FAULT_PERIOD;
        if (index == GFOPT_QEMU_FAULT_CHIP && k >= GFOPT_QEMU_FAULT_FROM &&
            k < GFOPT_QEMU_FAULT_TO) {
            return SIM_ERR_ADDR_NACK;
        }
    }
    for (i = 0; i < len; ++i) {
        const uint8_t r = (uint8_t)((reg + i) & 0x3Fu);
        if (r == ADXL345_REG_INT_SOURCE) {
            data[i] = (uint8_t)((c->data_ready ? ADXL345_INT_DATA_READY : 0u) |
                                (c->overrun ? ADXL345_INT_OVERRUN : 0u));
        } else {
            data[i] = c->regs[r];
        }
    }
    if (reg <= ADXL345_REG_DATAX0 + 5u && reg + len > ADXL345_REG_DATAX0 + 5u) {
        c->data_ready = c->overrun = 0;
    }
    return 0;
}

static int sim_write(void *ctx, uint8_t addr, uint8_t reg, uint8_t value)
{
    chip_of(ctx, addr)->regs[reg & 0x3Fu] = value;
    return 0;
}

const adxl345_bus_t adxl345_sim_buses[2] = {
    {sim_read, sim_write, (void *)(uintptr_t)0u},
    {sim_read, sim_write, (void *)(uintptr_t)1u},
};

void adxl345_sim_init(void)
{
    unsigned k;
    memset(chips, 0, sizeof chips);
    for (k = 0; k < ADXL345_SIM_CHIPS; ++k) {
        chips[k].regs[ADXL345_REG_DEVID] = ADXL345_DEVID;
    }
}

/* A new sample: gravity on Z (256 counts) plus a small pattern per chip and axis. */
void adxl345_sim_tick(void)
{
    unsigned k, axis;
    ++ticks;
    for (k = 0; k < ADXL345_SIM_CHIPS; ++k) {
        sim_chip_t *c = &chips[k];
        if (!(c->regs[ADXL345_REG_POWER_CTL] & ADXL345_POWER_MEASURE)) {
            continue;
        }
        for (axis = 0; axis < 3u; ++axis) {
            const int16_t v = (int16_t)((int)((ticks + 7u * k + 3u * axis) % 32u) - 16 +
                                        (axis == 2u ? 256 : 0));
            c->regs[ADXL345_REG_DATAX0 + 2u * axis] = (uint8_t)((uint16_t)v & 0xFFu);
            c->regs[ADXL345_REG_DATAX0 + 2u * axis + 1u] = (uint8_t)((uint16_t)v >> 8);
        }
        if (c->data_ready) {
            c->overrun = 1;
        }
        c->data_ready = 1;
    }
}
