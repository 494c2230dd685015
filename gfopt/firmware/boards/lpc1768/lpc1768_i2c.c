/* Polled I2C master for the LPC1768 (UM10360 chapter 19, master modes). */
#include "lpc1768_i2c.h"

#define PINSEL0 (*(volatile uint32_t *)0x4002C000u)
#define PINMODE0 (*(volatile uint32_t *)0x4002C040u)
#define PINMODE_OD0 (*(volatile uint32_t *)0x4002C068u)
#define PCONP (*(volatile uint32_t *)0x400FC0C4u)

typedef struct {
    volatile uint32_t CONSET, STAT, DAT, ADR0, SCLH, SCLL, CONCLR;
} i2c_regs_t;

#define I2C1 ((i2c_regs_t *)0x4005C000u)
#define I2C2 ((i2c_regs_t *)0x400A0000u)

#define AA 0x04u
#define SI 0x08u
#define STO 0x10u
#define STA 0x20u
#define I2EN 0x40u

/* PCLK 25 MHz: SCLH + SCLL = 63 gives 397 kHz, low time 1.5 us (>= 1.3 us). */
#define SCL_HIGH 25u
#define SCL_LOW 38u
/* About 2 ms at 100 MHz: many byte times at 400 kHz. */
#define WAIT_LIMIT 200000u

static i2c_regs_t *regs(unsigned bus) { return bus == 0 ? I2C1 : I2C2; }

void lpc_i2c_init(unsigned bus)
{
    i2c_regs_t *i2c = regs(bus);
    if (bus == 0) {
        PCONP |= (1u << 19);
        PINSEL0 = (PINSEL0 & ~0xFu) | 0xFu;               /* P0.0 SDA1, P0.1 SCL1 */
        PINMODE0 = (PINMODE0 & ~0xFu) | 0xAu;             /* neither pull-up nor down */
        PINMODE_OD0 |= (1u << 0) | (1u << 1);             /* open drain */
    } else {
        PCONP |= (1u << 26);
        PINSEL0 = (PINSEL0 & ~(0xFu << 20)) | (0xAu << 20); /* P0.10 SDA2, P0.11 SCL2 */
        PINMODE0 = (PINMODE0 & ~(0xFu << 20)) | (0xAu << 20);
        PINMODE_OD0 |= (1u << 10) | (1u << 11);
    }
    i2c->CONCLR = AA | SI | STA | I2EN;
    i2c->SCLH = SCL_HIGH;
    i2c->SCLL = SCL_LOW;
    i2c->CONSET = I2EN;
}

/* Wait for SI and return the status code, or 0xFF on a timeout. */
static uint32_t wait_si(i2c_regs_t *i2c)
{
    uint32_t n;
    for (n = 0; n < WAIT_LIMIT; ++n) {
        if (i2c->CONSET & SI) {
            return i2c->STAT & 0xF8u;
        }
    }
    return 0xFFu;
}

static uint32_t start(i2c_regs_t *i2c)
{
    i2c->CONSET = STA;
    i2c->CONCLR = SI;
    return wait_si(i2c);
}

static uint32_t send_byte(i2c_regs_t *i2c, uint8_t byte)
{
    i2c->DAT = byte;
    i2c->CONCLR = STA | SI;
    return wait_si(i2c);
}

static int stop(i2c_regs_t *i2c, int result)
{
    uint32_t n;
    i2c->CONSET = STO;
    i2c->CONCLR = SI | STA | AA;
    for (n = 0; n < WAIT_LIMIT && (i2c->CONSET & STO); ++n) {
    }
    return result;
}

int lpc_i2c_write_reg(unsigned bus, uint8_t addr, uint8_t reg, uint8_t value)
{
    i2c_regs_t *i2c = regs(bus);
    if (start(i2c) != 0x08u) return stop(i2c, -1);
    if (send_byte(i2c, (uint8_t)(addr << 1)) != 0x18u) return stop(i2c, -1);
    if (send_byte(i2c, reg) != 0x28u) return stop(i2c, -1);
    if (send_byte(i2c, value) != 0x28u) return stop(i2c, -1);
    return stop(i2c, 0);
}

int lpc_i2c_read_regs(unsigned bus, uint8_t addr, uint8_t reg, uint8_t *data, size_t len)
{
    i2c_regs_t *i2c = regs(bus);
    size_t i;
    if (len == 0) return 0;
    if (start(i2c) != 0x08u) return stop(i2c, -1);
    if (send_byte(i2c, (uint8_t)(addr << 1)) != 0x18u) return stop(i2c, -1);
    if (send_byte(i2c, reg) != 0x28u) return stop(i2c, -1);
    if (start(i2c) != 0x10u) return stop(i2c, -1); /* repeated start */
    if (send_byte(i2c, (uint8_t)((addr << 1) | 1u)) != 0x40u) return stop(i2c, -1);
    for (i = 0; i < len; ++i) {
        uint32_t status;
        if (i + 1 < len) {
            i2c->CONSET = AA; /* acknowledge: more bytes wanted */
        } else {
            i2c->CONCLR = AA; /* not-acknowledge the last byte */
        }
        i2c->CONCLR = SI;
        status = wait_si(i2c);
        if (status != (i + 1 < len ? 0x50u : 0x58u)) return stop(i2c, -1);
        data[i] = (uint8_t)i2c->DAT;
    }
    return stop(i2c, 0);
}
