/* The chips of a board (see gfopt_sensors.h). */
#include "gfopt_sensors.h"

#include <string.h>

static void failed(gfopt_sensors_t *s, unsigned chip, int code)
{
    s->stats[chip].errors++;
    s->stats[chip].last_error = (uint8_t)(-code);
    s->configured &= (uint8_t)~(1u << chip);
}

uint8_t gfopt_sensors_init(gfopt_sensors_t *s, unsigned n_chips, const adxl345_bus_t *buses,
                           uint8_t rate_code)
{
    unsigned chip;
    memset(s, 0, sizeof *s);
    s->n_chips = (uint8_t)(n_chips > GFOPT_MAX_CHIPS ? GFOPT_MAX_CHIPS : n_chips);
    for (chip = 0; chip < s->n_chips; ++chip) {
        adxl345_t *dev = &s->dev[chip];
        int r;
        dev->bus = &buses[chip / 2u];
        dev->addr = (chip & 1u) ? ADXL345_ADDR_HIGH : ADXL345_ADDR_LOW;
        dev->rate_code = rate_code;
        r = adxl345_init(dev);
        if (r == 0) {
            s->present |= (uint8_t)(1u << chip);
            s->configured |= (uint8_t)(1u << chip);
        } else {
            s->stats[chip].last_error = (uint8_t)(-r);
        }
    }
    return s->present;
}

void gfopt_sensors_sync(gfopt_sensors_t *s, uint32_t (*micros)(void), uint32_t wait_us)
{
    s->micros = micros;
    s->wait_us = wait_us;
}

/* One reading; while DATA_READY is clear, again, up to the sync wait. */
static int read_synced(const gfopt_sensors_t *s, const adxl345_t *dev, adxl345_sample_t *out)
{
    int r = adxl345_read(dev, out);
    if (r == 0 && !out->fresh && s->micros != NULL) {
        const uint32_t start = s->micros();
        while (r == 0 && !out->fresh && (uint32_t)(s->micros() - start) < s->wait_us) {
            r = adxl345_read(dev, out);
        }
    }
    return r;
}

uint8_t gfopt_sensors_read(gfopt_sensors_t *s, int16_t raw[][3])
{
    unsigned chip;
    uint8_t read = 0;
    for (chip = 0; chip < s->n_chips; ++chip) {
        adxl345_sample_t sample;
        int r;
        if (!(s->configured & (1u << chip))) {
            /* After a failure: set the chip up again (it may have been reset). */
            s->stats[chip].recoveries++;
            r = adxl345_init(&s->dev[chip]);
            if (r != 0) {
                failed(s, chip, r);
                continue;
            }
            s->configured |= (uint8_t)(1u << chip);
            s->present |= (uint8_t)(1u << chip);
        }
        r = read_synced(s, &s->dev[chip], &sample);
        if (r != 0) {
            failed(s, chip, r);
            continue;
        }
        if (!sample.fresh) {
            s->stats[chip].duplicates++;
        }
        if (sample.overrun) {
            s->stats[chip].skips++;
        }
        memcpy(raw[chip], sample.xyz, sizeof sample.xyz);
        read |= (uint8_t)(1u << chip);
    }
    return read;
}
