/* Polled I2C master for the LPC1768 (UM10360 chapter 19, master modes; see
 * lpc1768_i2c.h for the timeouts and the bus clear). */
#include "lpc1768_i2c.h"

#include "lpc1768_time.h"
#include "regs/lpc17xx_gpio.h"
#include "regs/lpc17xx_i2c.h"
#include "regs/lpc17xx_mmio.h"
#include "regs/lpc17xx_pinsel.h"
#include "regs/lpc17xx_sc.h"

/* PCLK 25 MHz: SCLH + SCLL = 63 gives 397 kHz, low time 1.5 us (>= 1.3 us). */
#define SCL_HIGH 25u
#define SCL_LOW 38u
/* Half a clock of the GPIO bus clear (100 kHz, standard mode). */
#define CLEAR_HALF_US 5u
#define CLEAR_CLOCKS 9u

typedef struct {
    uint32_t base;
    uint32_t power;
    uint8_t sda, scl; /* P0 pin numbers */
    uint8_t func;     /* their I2C function in PINSEL0 */
} bus_t;

static const bus_t buses[2] = {
    {I2C1_BASE, PCONP_I2C1, 0u, 1u, PIN_FUNC_ALT3},
    {I2C2_BASE, PCONP_I2C2, 10u, 11u, PIN_FUNC_ALT2},
};

static void pins(const bus_t *b, uint32_t func)
{
    MMIO_FIELD(PINSEL0, PIN_FIELD(b->sda) | PIN_FIELD(b->scl),
               PIN_FUNC(b->sda, func) | PIN_FUNC(b->scl, func));
}

static void peripheral_init(const bus_t *b)
{
    MMIO_WRITE(I2C_CONCLR(b->base), I2C_AA | I2C_SI | I2C_STA | I2C_EN);
    MMIO_WRITE(I2C_SCLH(b->base), SCL_HIGH);
    MMIO_WRITE(I2C_SCLL(b->base), SCL_LOW);
    MMIO_WRITE(I2C_CONSET(b->base), I2C_EN);
}

static int sda_high(const bus_t *b) { return (MMIO_READ(FIO0PIN) & GPIO_BIT(b->sda)) != 0; }

/* Open drain as GPIO: a pin is released (high through the pull-up) as an
 * input and pulled low as an output driving 0. */
static void line(uint8_t pin, int high)
{
    if (high) {
        MMIO_CLEAR(FIO0DIR, GPIO_BIT(pin));
    } else {
        MMIO_WRITE(FIO0CLR, GPIO_BIT(pin));
        MMIO_SET(FIO0DIR, GPIO_BIT(pin));
    }
}

int lpc_i2c_recover(unsigned bus)
{
    const bus_t *b = &buses[bus & 1u];
    unsigned n;
    int ok;
    MMIO_WRITE(I2C_CONCLR(b->base), I2C_EN);
    line(b->sda, 1);
    line(b->scl, 1);
    pins(b, PIN_FUNC_GPIO);
    lpc_delay_us(CLEAR_HALF_US);
    /* A device stuck in a read holds SDA low until it has clocked out its byte. */
    for (n = 0; n < CLEAR_CLOCKS && !sda_high(b); ++n) {
        line(b->scl, 0);
        lpc_delay_us(CLEAR_HALF_US);
        line(b->scl, 1);
        lpc_delay_us(CLEAR_HALF_US);
    }
    ok = sda_high(b);
    /* STOP: SDA rises while SCL is high. */
    line(b->scl, 0);
    lpc_delay_us(CLEAR_HALF_US);
    line(b->sda, 0);
    lpc_delay_us(CLEAR_HALF_US);
    line(b->scl, 1);
    lpc_delay_us(CLEAR_HALF_US);
    line(b->sda, 1);
    lpc_delay_us(CLEAR_HALF_US);
    pins(b, b->func);
    peripheral_init(b);
    return ok ? LPC_I2C_OK : LPC_I2C_ERR_STUCK;
}

int lpc_i2c_init(unsigned bus)
{
    const bus_t *b = &buses[bus & 1u];
    MMIO_SET(SC_PCONP, b->power);
    MMIO_FIELD(PINMODE0, PIN_FIELD(b->sda) | PIN_FIELD(b->scl),
               PIN_FUNC(b->sda, PIN_MODE_NO_PULL) | PIN_FUNC(b->scl, PIN_MODE_NO_PULL));
    MMIO_SET(PINMODE_OD0, GPIO_BIT(b->sda) | GPIO_BIT(b->scl));
    return lpc_i2c_recover(bus);
}

/* Wait for SI; the status code, or -1 on a timeout. */
static int wait_si(const bus_t *b)
{
    const uint32_t start = lpc_micros();
    for (;;) {
        if (MMIO_READ(I2C_CONSET(b->base)) & I2C_SI) {
            return (int)(MMIO_READ(I2C_STAT(b->base)) & I2C_STAT_MASK);
        }
        if ((uint32_t)(lpc_micros() - start) > LPC_I2C_TIMEOUT_US) {
            return -1;
        }
    }
}

/* The error for an unexpected status (or a timeout). */
static int error_of(int status)
{
    switch (status) {
    case -1: return LPC_I2C_ERR_TIMEOUT;
    case I2C_ST_SLA_W_NACK:
    case I2C_ST_SLA_R_NACK: return LPC_I2C_ERR_ADDR_NACK;
    case I2C_ST_DATA_W_NACK: return LPC_I2C_ERR_DATA_NACK;
    case I2C_ST_ARB_LOST: return LPC_I2C_ERR_ARBITRATION;
    case I2C_ST_BUS_ERROR: return LPC_I2C_ERR_BUS;
    default: return LPC_I2C_ERR_STATE;
    }
}

/* End a transfer: STOP, and after a timeout or bus error the bus clear. */
static int finish(const bus_t *b, unsigned bus, int result)
{
    const uint32_t start = lpc_micros();
    MMIO_WRITE(I2C_CONSET(b->base), I2C_STO);
    MMIO_WRITE(I2C_CONCLR(b->base), I2C_SI | I2C_STA | I2C_AA);
    while (MMIO_READ(I2C_CONSET(b->base)) & I2C_STO) {
        if ((uint32_t)(lpc_micros() - start) > LPC_I2C_TIMEOUT_US) {
            if (result == LPC_I2C_OK) {
                result = LPC_I2C_ERR_TIMEOUT;
            }
            break;
        }
    }
    if (result == LPC_I2C_ERR_TIMEOUT || result == LPC_I2C_ERR_BUS) {
        (void)lpc_i2c_recover(bus);
    }
    return result;
}

static int start(const bus_t *b, int expected)
{
    int status;
    MMIO_WRITE(I2C_CONSET(b->base), I2C_STA);
    MMIO_WRITE(I2C_CONCLR(b->base), I2C_SI);
    status = wait_si(b);
    return status == expected ? LPC_I2C_OK : error_of(status);
}

static int send_byte(const bus_t *b, uint8_t byte, int expected)
{
    int status;
    MMIO_WRITE(I2C_DAT(b->base), byte);
    MMIO_WRITE(I2C_CONCLR(b->base), I2C_STA | I2C_SI);
    status = wait_si(b);
    return status == expected ? LPC_I2C_OK : error_of(status);
}

int lpc_i2c_write_reg(unsigned bus, uint8_t addr, uint8_t reg, uint8_t value)
{
    const bus_t *b = &buses[bus & 1u];
    int r = start(b, I2C_ST_START);
    if (r == LPC_I2C_OK) r = send_byte(b, (uint8_t)(addr << 1), I2C_ST_SLA_W_ACK);
    if (r == LPC_I2C_OK) r = send_byte(b, reg, I2C_ST_DATA_W_ACK);
    if (r == LPC_I2C_OK) r = send_byte(b, value, I2C_ST_DATA_W_ACK);
    return finish(b, bus, r);
}

int lpc_i2c_read_regs(unsigned bus, uint8_t addr, uint8_t reg, uint8_t *data, size_t len)
{
    const bus_t *b = &buses[bus & 1u];
    size_t i;
    int r;
    if (len == 0) return LPC_I2C_OK;
    r = start(b, I2C_ST_START);
    if (r == LPC_I2C_OK) r = send_byte(b, (uint8_t)(addr << 1), I2C_ST_SLA_W_ACK);
    if (r == LPC_I2C_OK) r = send_byte(b, reg, I2C_ST_DATA_W_ACK);
    if (r == LPC_I2C_OK) r = start(b, I2C_ST_REP_START);
    if (r == LPC_I2C_OK) r = send_byte(b, (uint8_t)((addr << 1) | 1u), I2C_ST_SLA_R_ACK);
    for (i = 0; r == LPC_I2C_OK && i < len; ++i) {
        const int last = i + 1 == len;
        int status;
        if (last) {
            MMIO_WRITE(I2C_CONCLR(b->base), I2C_AA); /* not-acknowledge the last byte */
        } else {
            MMIO_WRITE(I2C_CONSET(b->base), I2C_AA); /* acknowledge: more bytes wanted */
        }
        MMIO_WRITE(I2C_CONCLR(b->base), I2C_SI);
        status = wait_si(b);
        if (status != (last ? (int)I2C_ST_DATA_R_NACK : (int)I2C_ST_DATA_R_ACK)) {
            r = error_of(status);
            break;
        }
        data[i] = (uint8_t)MMIO_READ(I2C_DAT(b->base));
    }
    return finish(b, bus, r);
}
