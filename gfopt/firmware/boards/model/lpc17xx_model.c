/* A register-level model of the LPC17xx peripherals the LPC1768 board uses,
 * with ADXL345 models on its two I2C buses: the host build of the real
 * drivers (GFOPT_MMIO_MODEL, regs/lpc17xx_mmio.h) runs against it.
 *
 * This is a model, not the chip. It is strict where the chip is:
 *  - I2C (UM10360 ch. 19): status codes; SI rises a byte time after the action
 *    (plus any clock stretching by the chip); STO is carried out only once SI
 *    is cleared (set while SI is set it waits, and CONSET.STO stays set); STA
 *    on a busy bus waits for the bus to be free; I2DAT is written only while
 *    SI is set; the peripheral reaches the bus only when it is powered
 *    (PCONP), enabled (I2EN) and both pins have their I2C function (PINSEL0);
 *    without open-drain mode (PINMODE_OD0) the pins drive high against the
 *    chips' acknowledge, so every address is not acknowledged.
 *  - Open-drain SDA/SCL with GPIO control of the pins (the bus clear).
 *  - PCONP gates every modelled peripheral (reset value 0x042887DE): a
 *    powered-down block reads 0 and ignores writes.
 *  - The watchdog counts down from WDTC at its clock (WDCLKSEL: IRC 4 MHz / 4,
 *    or PCLK / 4); a feed is 0xAA then 0x55 with no register access between
 *    them (anything else is a feed error: an immediate reset); a feed begun
 *    with interrupts enabled while an interrupt is enabled in the NVIC is a
 *    feed error too (an interrupt could split it). A timeout or a feed error
 *    sets RSID.WDTR and WDMOD.WDTOF and is counted as a reset.
 *  - RSID is write-1-to-clear.
 *  - UART0 at the baud its DLL/DLM/FDR give from PCLK (CCLK 100 MHz assumed):
 *    THRE only when the transmit FIFO is empty, 16-byte FIFOs both ways, a
 *    byte takes 10 bit times; the receive FIFO overruns when the core does not
 *    empty it in time. A paced host (model_host_*) sends frames at its own
 *    baud with a window on the estimates it has received, and decodes what
 *    the board sends.
 *  - Interrupts (UART0 receive, TIMER0 match) are taken between register
 *    accesses while the core has them enabled; WFI waits for the next one.
 *  - TIMER1's count of PCLK / (PR + 1), TIMER0's match, PLL0's feed and lock.
 *  - ADXL345 register map (DEVID, auto-increment, DATA_READY and OVERRUN in
 *    INT_SOURCE), and optionally each chip's own 100 Hz sample clock.
 * Model time advances 250 ns per register access; an I2C byte takes 25 us.
 * Faults per chip: NACK the address or data, stall (no bus event ever), a
 * wrong DEVID, a reset during a read that leaves the chip holding SDA low
 * until it has seen some SCL clocks, clock stretching, and another master
 * holding the bus. */
#include <stdint.h>
#include <string.h>

#include "cortexm_handlers.h"
#include "cortexm_scb.h"
#include "gfopt_protocol.h"
#include "regs/lpc17xx_gpio.h"
#include "regs/lpc17xx_i2c.h"
#include "regs/lpc17xx_mmio.h"
#include "regs/lpc17xx_pinsel.h"
#include "regs/lpc17xx_sc.h"
#include "regs/lpc17xx_timer.h"
#include "regs/lpc17xx_uart.h"
#include "regs/lpc17xx_wdt.h"

#define ACCESS_NS 250u
#define BYTE_NS 25000u
#define CHIPS 4
#define STORE 256

/* Faults (model_fault kind) */
#define FAULT_NACK_ADDR 1
#define FAULT_NACK_DATA 2
#define FAULT_STALL 3
#define FAULT_DEVID 4
#define FAULT_RESET_IN_READ 5 /* a: byte index of the next burst read, b: SCL clocks held */
#define FAULT_ARBITRATION 6   /* arbitration lost while addressing the chip (a times) */
#define FAULT_BUS_ERROR 7     /* a bus error while addressing the chip (a times) */
#define FAULT_STRETCH 8       /* the chip stretches SCL a us after each of its next b bytes */
#define FAULT_BUSY 9          /* another master holds the chip's bus for a us from now */

#define PCONP_RESET 0x042887DEu
#define CCLK_HZ 100000000ull
#define UART_FIFO 16u
#define WDCLKSEL_PCLK 1u
#define IRQ_TIMER0 1u
#define IRQ_UART0 5u
#define HOST_FRAMES 4096

void UART0_IRQHandler(void);
void TIMER0_IRQHandler(void);

typedef struct {
    uint8_t regs[64];
    uint8_t ptr;
    uint8_t phase; /* 0 idle, 1 expect register, 2 write data, 3 read */
    uint8_t data_ready, overrun;
    int16_t xyz[3];
    int nack_addr, nack_data, stall, arb, bus_error; /* remaining counts (-1: forever) */
    int reset_at, hold_clocks;       /* reset during read: byte index (-1 none), clocks */
    int read_index;
    int holding_sda;                 /* SCL clocks until it lets SDA go (0: released) */
    uint32_t stretch_ns;             /* SCL stretched after each byte ... */
    int stretch_bytes;               /* ... for this many more bytes */
    uint32_t transactions;
    uint64_t sample_at; /* a scheduled sample arrives at this model time (0: none) */
    int16_t next_xyz[3];
} chip_t;

typedef struct {
    uint32_t base, power;
    uint8_t sda, scl, func;
    uint32_t con, dat, status;
    uint64_t si_at; /* SI rises at this time (0: not pending) */
    int master;     /* a START has been sent */
    int target;     /* chip addressed, -1 none */
    int hung;       /* a stalled chip or held SDA: no event ever */
    int start_pending; /* STA set on a busy bus: sent once it is free */
    uint64_t busy_until; /* another master holds the bus until then */
} bus_model_t;

static struct {
    uint64_t now;
    uint32_t addr[STORE], value[STORE];
    int n;
    bus_model_t bus[2];
    chip_t chip[CHIPS];
    uint64_t t1_zero;
    uint32_t pll_con, pll_cfg, pll_con_pending, pll_cfg_pending, feed_state;
    uint32_t gpio_dir, gpio_out;
    uint8_t rx[256];
    unsigned rx_head, rx_tail;
    uint32_t tx_count;
    int events[256];
    uint32_t event_at[256];
    unsigned n_events;
    int irq_masked;
    cortexm_fault_record_t fault;
    /* UART0 */
    uint32_t uart_ier, uart_dlm;
    uint64_t tx_free_at;                 /* the wire finishes the bytes written by then */
    uint8_t tx_byte[64];                 /* bytes on their way to the host, and when */
    uint64_t tx_done[64];
    unsigned tx_head, tx_tail;
    uint32_t tx_lost, rx_overruns;
    /* The paced host: frames, the window, and what it has decoded. */
    const uint8_t *host_data;
    const uint32_t *host_start; /* frame k is host_data[start[k] .. start[k + 1]) */
    unsigned host_frames, host_preamble, host_window, host_frame, host_pos;
    uint64_t host_byte_ns, host_next_at;
    gfopt_decoder_t host_dec;
    gfopt_frame_t host_rx;
    uint32_t host_estimates, host_measured, host_acks, host_bad, host_other;
    int host_acked;
    /* TIMER0 */
    uint64_t t0_next;
    /* Interrupts */
    uint32_t nvic_enabled;
    int in_irq;
    /* Watchdog */
    int wdt_running, wdt_after_first;
    uint64_t wdt_deadline, wdt_last_feed, wdt_max_gap;
    uint32_t wdt_feeds, wdt_resets, wdt_feed_errors, wdt_unmasked_feeds;
    /* Chips' own sample clocks (0: off) */
    uint64_t chip_period_ns, chip_next_at;
    uint32_t chip_samples;
    /* Writes in order: (address, value), for checks of register sequences. */
    uint32_t log_addr[4096], log_value[4096];
    unsigned n_log;
} m;

static uint32_t *slot(uint32_t addr)
{
    int i;
    for (i = 0; i < m.n; ++i) {
        if (m.addr[i] == addr) return &m.value[i];
    }
    if (m.n == STORE) return &m.value[STORE - 1];
    m.addr[m.n] = addr;
    m.value[m.n] = 0;
    return &m.value[m.n++];
}

static chip_t *chip_at(const bus_model_t *b, uint8_t addr)
{
    const int first = b == &m.bus[0] ? 0 : 2;
    if (addr == 0x53u) return &m.chip[first];
    if (addr == 0x1Du) return &m.chip[first + 1];
    return NULL;
}

static void chip_defaults(chip_t *c, int keep_faults)
{
    int nack_addr = c->nack_addr, nack_data = c->nack_data, stall = c->stall;
    int arb = c->arb, bus_error = c->bus_error;
    memset(c->regs, 0, sizeof c->regs);
    c->regs[0x00] = 0xE5u;
    c->regs[0x2C] = 0x0Au;
    c->regs[0x30] = 0x02u;
    c->ptr = 0;
    c->phase = 0;
    c->data_ready = c->overrun = 0;
    if (!keep_faults) {
        c->nack_addr = c->nack_data = c->stall = c->arb = c->bus_error = 0;
        c->reset_at = -1;
        c->holding_sda = 0;
        memset(c->xyz, 0, sizeof c->xyz);
        c->transactions = 0;
    } else {
        c->nack_addr = nack_addr;
        c->nack_data = nack_data;
        c->stall = stall;
        c->arb = arb;
        c->bus_error = bus_error;
    }
}

static int take(int *count)
{
    if (*count == 0) return 0;
    if (*count > 0) --*count;
    return 1;
}

static uint8_t chip_read(chip_t *c)
{
    const uint8_t reg = c->ptr;
    uint8_t v;
    if (reg == 0x30u) {
        v = (uint8_t)((c->data_ready ? 0x80u : 0u) | (c->overrun ? 0x01u : 0u) | 0x02u);
    } else if (reg >= 0x32u && reg <= 0x37u) {
        const uint16_t word = (uint16_t)c->xyz[(reg - 0x32u) / 2u];
        v = (uint8_t)((reg - 0x32u) % 2u ? word >> 8 : word & 0xFFu);
        if (reg == 0x37u) c->data_ready = c->overrun = 0;
    } else {
        v = c->regs[reg & 0x3Fu];
    }
    c->ptr = (uint8_t)((c->ptr + 1u) & 0x3Fu);
    return v;
}

static int any_holding(const bus_model_t *b)
{
    const int first = b == &m.bus[0] ? 0 : 2;
    return m.chip[first].holding_sda > 0 || m.chip[first + 1].holding_sda > 0;
}

static void raise_si(bus_model_t *b, uint32_t status)
{
    uint64_t stretch = 0;
    if (b->target >= 0 && m.chip[b->target].stretch_bytes > 0) {
        m.chip[b->target].stretch_bytes--;
        stretch = m.chip[b->target].stretch_ns;
    }
    b->status = status;
    b->si_at = m.now + BYTE_NS + stretch;
}

static int powered(uint32_t bit) { return (*slot(SC_PCONP) & bit) != 0; }

static uint32_t pin_func(uint8_t pin)
{
    return (*slot(PINSEL0) >> (2u * pin)) & 3u;
}

/* The peripheral drives the pins: powered, enabled, both pins in their I2C function. */
static int bus_connected(const bus_model_t *b)
{
    return powered(b->power) && (b->con & I2C_EN) && pin_func(b->sda) == b->func &&
           pin_func(b->scl) == b->func;
}

/* Both pins open-drain: a chip can pull SDA low to acknowledge. */
static int bus_open_drain(const bus_model_t *b)
{
    const uint32_t both = GPIO_BIT(b->sda) | GPIO_BIT(b->scl);
    return (*slot(PINMODE_OD0) & both) == both;
}

/* The peripheral's next action once SI is cleared (or STA set while idle). */
static void step(bus_model_t *b)
{
    chip_t *c = b->target >= 0 ? &m.chip[b->target] : NULL;
    if (!bus_connected(b)) {
        return; /* the peripheral does not reach the pins: nothing happens on the bus */
    }
    if (b->hung || any_holding(b)) {
        b->hung = 1;
        return; /* SDA low or a stalled chip: no event ever */
    }
    if (b->con & I2C_STA) {
        raise_si(b, b->master ? I2C_ST_REP_START : I2C_ST_START);
        b->master = 1;
        return;
    }
    switch (b->status) {
    case I2C_ST_START:
    case I2C_ST_REP_START: {
        const uint8_t addr = (uint8_t)(b->dat >> 1), read = (uint8_t)(b->dat & 1u);
        chip_t *t = chip_at(b, addr);
        if (t != NULL && take(&t->stall)) {
            b->hung = 1;
            return;
        }
        if (t != NULL && take(&t->arb)) {
            b->master = 0;
            raise_si(b, I2C_ST_ARB_LOST);
            return;
        }
        if (t != NULL && take(&t->bus_error)) {
            raise_si(b, I2C_ST_BUS_ERROR);
            return;
        }
        if (t == NULL || !bus_open_drain(b) || take(&t->nack_addr)) {
            /* (Pins driven high, not open drain: the chip's acknowledge cannot pull SDA low.) */
            b->target = -1;
            raise_si(b, read ? I2C_ST_SLA_R_NACK : I2C_ST_SLA_W_NACK);
            return;
        }
        b->target = (int)(t - m.chip);
        t->phase = read ? 3u : 1u;
        t->read_index = 0;
        t->transactions++;
        raise_si(b, read ? I2C_ST_SLA_R_ACK : I2C_ST_SLA_W_ACK);
        return;
    }
    case I2C_ST_SLA_W_ACK:
    case I2C_ST_DATA_W_ACK:
        if (c == NULL) return;
        if (take(&c->nack_data)) {
            raise_si(b, I2C_ST_DATA_W_NACK);
            return;
        }
        if (c->phase == 1u) {
            c->ptr = (uint8_t)(b->dat & 0x3Fu);
            c->phase = 2u;
        } else {
            c->regs[c->ptr & 0x3Fu] = (uint8_t)b->dat;
            c->ptr = (uint8_t)((c->ptr + 1u) & 0x3Fu);
        }
        raise_si(b, I2C_ST_DATA_W_ACK);
        return;
    case I2C_ST_SLA_R_ACK:
    case I2C_ST_DATA_R_ACK:
        if (c == NULL) return;
        if (c->reset_at >= 0 && c->read_index == c->reset_at) {
            /* The chip resets in the middle of its byte: set-up lost, SDA held. */
            const int clocks = c->hold_clocks;
            c->reset_at = -1;
            chip_defaults(c, 1);
            c->holding_sda = clocks;
            b->hung = 1;
            return;
        }
        c->read_index++;
        b->dat = chip_read(c);
        raise_si(b, (b->con & I2C_AA) ? I2C_ST_DATA_R_ACK : I2C_ST_DATA_R_NACK);
        return;
    default:
        return;
    }
}

static void stop(bus_model_t *b)
{
    if (any_holding(b)) {
        return; /* no STOP while SDA is held low: STO stays set */
    }
    b->con &= ~I2C_STO;
    if (b->target >= 0) m.chip[b->target].phase = 0;
    b->master = 0;
    b->target = -1;
    b->status = I2C_ST_IDLE;
    b->si_at = 0;
    b->hung = 0;
}

static bus_model_t *bus_of(uint32_t addr, uint32_t *off)
{
    int i;
    for (i = 0; i < 2; ++i) {
        if (addr >= m.bus[i].base && addr < m.bus[i].base + 0x20u) {
            *off = addr - m.bus[i].base;
            return &m.bus[i];
        }
    }
    return NULL;
}

static int pin_is_gpio(uint8_t pin)
{
    return (*slot(PINSEL0) & PIN_FIELD(pin)) == PIN_FUNC(pin, PIN_FUNC_GPIO);
}

/* Open-drain level: low if the GPIO drives it low or a chip holds SDA. */
static int level(uint8_t pin)
{
    int i;
    if (pin_is_gpio(pin) && (m.gpio_dir & GPIO_BIT(pin)) && !(m.gpio_out & GPIO_BIT(pin))) {
        return 0;
    }
    for (i = 0; i < 2; ++i) {
        if (pin == m.bus[i].sda && any_holding(&m.bus[i])) return 0;
    }
    return 1;
}

static void gpio_changed(uint32_t old_scl_sda[4])
{
    int i;
    for (i = 0; i < 2; ++i) {
        bus_model_t *b = &m.bus[i];
        const int scl = level(b->scl), sda = level(b->sda);
        if (!old_scl_sda[2 * i] && scl) { /* SCL rising edge: a held chip clocks a bit out */
            int k;
            for (k = 2 * i; k < 2 * i + 2; ++k) {
                if (m.chip[k].holding_sda > 0) m.chip[k].holding_sda--;
            }
        }
        if (!old_scl_sda[2 * i + 1] && sda && scl) { /* STOP on the wire */
            stop(b);
            b->con &= ~I2C_STO;
        }
    }
}

static void levels(uint32_t out[4])
{
    out[0] = (uint32_t)level(m.bus[0].scl);
    out[1] = (uint32_t)level(m.bus[0].sda);
    out[2] = (uint32_t)level(m.bus[1].scl);
    out[3] = (uint32_t)level(m.bus[1].sda);
}

static void new_sample(chip_t *c, const int16_t xyz[3])
{
    if (c->data_ready) c->overrun = 1;
    memcpy(c->xyz, xyz, sizeof c->xyz);
    c->data_ready = 1;
}

/* Scheduled samples whose time has come; as on the ADXL345, a sample does not
 * replace the data registers during a read of them (it waits for its end). */
static void chip_clocks(void)
{
    int k;
    for (k = 0; k < CHIPS; ++k) {
        if (m.chip[k].sample_at && m.now >= m.chip[k].sample_at && m.chip[k].phase != 3u) {
            m.chip[k].sample_at = 0;
            new_sample(&m.chip[k], m.chip[k].next_xyz);
        }
    }
    while (m.chip_period_ns && m.now >= m.chip_next_at) {
        for (k = 0; k < CHIPS; ++k) {
            const int16_t v = (int16_t)((m.chip_samples * 7u + (uint32_t)k * 13u) % 200u);
            const int16_t xyz[3] = {(int16_t)(v - 100), (int16_t)(50 - v / 2), (int16_t)(256 + v)};
            new_sample(&m.chip[k], xyz);
        }
        m.chip_samples++;
        m.chip_next_at += m.chip_period_ns;
    }
}

/* ---- clocks ---- */

static uint64_t pclk_hz(uint32_t sel_reg, unsigned shift)
{
    static const unsigned div[4] = {4u, 1u, 2u, 8u};
    return CCLK_HZ / div[(*slot(sel_reg) >> shift) & 3u];
}

/* ---- UART0 ---- */

static uint64_t uart_byte_ns(void)
{
    const uint32_t dl = (*slot(U0DLL) & 0xFFu) | ((m.uart_dlm & 0xFFu) << 8);
    const uint32_t fdr = *slot(U0FDR);
    const uint32_t add = fdr & 15u, mul = (fdr >> 4) & 15u ? (fdr >> 4) & 15u : 1u;
    if (dl == 0u) return 0;
    return (uint64_t)(10.0 * 16.0 * dl * (1.0 + (double)add / mul) * 1e9 /
                      (double)pclk_hz(SC_PCLKSEL0, 6u) + 0.5);
}

/* The host's bytes and the board's agree on the baud within 2 % (else garbled). */
static int baud_matches(void)
{
    const double board = (double)uart_byte_ns(), host = (double)m.host_byte_ns;
    return board > 0.0 && host > 0.0 && board < 1.02 * host && board > 0.98 * host;
}

/* Bytes in the transmit FIFO (the one in the shift register not counted). */
static unsigned tx_fifo_level(void)
{
    const uint64_t bns = uart_byte_ns();
    uint64_t n;
    if (bns == 0 || m.tx_free_at <= m.now) return 0;
    n = (m.tx_free_at - m.now + bns - 1u) / bns;
    return n > 0 ? (unsigned)(n - 1u) : 0u;
}

static void uart_tx(uint8_t byte)
{
    const uint64_t bns = uart_byte_ns();
    if (bns == 0 || tx_fifo_level() >= UART_FIFO || m.tx_head - m.tx_tail >= 64u) {
        m.tx_lost++;
        return;
    }
    m.tx_free_at = (m.tx_free_at > m.now ? m.tx_free_at : m.now) + bns;
    m.tx_byte[m.tx_head & 63u] = m.host_byte_ns && !baud_matches() ? (uint8_t)(byte ^ 0x5Au) : byte;
    m.tx_done[m.tx_head & 63u] = m.tx_free_at;
    m.tx_head++;
}

static unsigned rx_level(void) { return m.rx_head - m.rx_tail; }

static void uart_rx_byte(uint8_t byte)
{
    if (rx_level() >= UART_FIFO) {
        m.rx_overruns++; /* the core did not empty the FIFO in time */
        return;
    }
    m.rx[m.rx_head++ & 0xFFu] = byte;
}

/* ---- the paced host ---- */

static int host_may_send(unsigned frame)
{
    if (frame >= m.host_frames) return 0;
    if (frame < m.host_preamble) return 1;
    return m.host_acked && frame - m.host_preamble < m.host_estimates + m.host_window;
}

static void host_receive(uint8_t byte)
{
    int r = gfopt_decoder_push(&m.host_dec, byte, &m.host_rx);
    if (r == GFOPT_DECODE_CORRUPT) {
        m.host_bad++;
    } else if (r == GFOPT_DECODE_FRAME) {
        if (m.host_rx.type == GFOPT_MSG_ACK) {
            m.host_acks++;
            m.host_acked = 1;
        } else if (m.host_rx.type == GFOPT_MSG_MEASURED) {
            m.host_measured++;
        } else if (m.host_rx.type == GFOPT_MSG_ESTIMATE && (!m.host_frames || m.host_acked)) {
            if (!m.host_frames || m.host_rx.seq == (uint16_t)m.host_estimates) m.host_estimates++;
        } else {
            m.host_other++;
        }
    }
}

static void host_tick(void)
{
    while (m.tx_tail != m.tx_head && m.tx_done[m.tx_tail & 63u] <= m.now) {
        host_receive(m.tx_byte[m.tx_tail & 63u]);
        m.tx_tail++;
    }
    if (!m.host_byte_ns) return;
    if (!host_may_send(m.host_frame)) {
        if (m.host_next_at < m.now) m.host_next_at = m.now; /* idle: the line restarts now */
        return;
    }
    while (host_may_send(m.host_frame) && m.now >= m.host_next_at + m.host_byte_ns) {
        const uint8_t byte = m.host_data[m.host_start[m.host_frame] + m.host_pos];
        m.host_next_at += m.host_byte_ns;
        uart_rx_byte(baud_matches() ? byte : (uint8_t)(byte ^ 0x5Au));
        if (m.host_start[m.host_frame] + ++m.host_pos >= m.host_start[m.host_frame + 1]) {
            m.host_frame++;
            m.host_pos = 0;
        }
    }
}

/* ---- TIMER0 ---- */

static uint64_t t0_period_ns(void)
{
    const uint64_t ticks = ((uint64_t)*slot(TIMER_MR0(T0_BASE)) + 1u) *
                           ((uint64_t)*slot(TIMER_PR(T0_BASE)) + 1u);
    return ticks * 1000000000ull / pclk_hz(SC_PCLKSEL0, 2u);
}

static int t0_running(void)
{
    return powered(PCONP_TIM0) && (*slot(TIMER_TCR(T0_BASE)) & TCR_ENABLE) &&
           !(*slot(TIMER_TCR(T0_BASE)) & TCR_RESET) && m.t0_next;
}

static void t0_tick(void)
{
    while (t0_running() && m.now >= m.t0_next) {
        if (*slot(TIMER_MCR(T0_BASE)) & MCR_MR0_INTERRUPT) *slot(TIMER_IR(T0_BASE)) |= IR_MR0;
        m.t0_next += t0_period_ns();
    }
}

/* ---- the watchdog ---- */

static uint64_t wdt_period_ns(void)
{
    const uint32_t sel = *slot(WDT_CLKSEL) & 3u;
    const uint64_t hz = sel == WDCLKSEL_PCLK ? pclk_hz(SC_PCLKSEL0, 0u) / 4u
                        : sel == 2u ? 32768u / 4u : 4000000u / 4u;
    const uint64_t tc = *slot(WDT_TC) < 0xFFu ? 0xFFu : *slot(WDT_TC);
    return tc * 1000000000ull / hz;
}

static void wdt_reset(void)
{
    m.wdt_resets++;
    *slot(SC_RSID) |= RSID_WDTR;
    *slot(WDT_MOD) |= WDMOD_WDTOF;
    m.wdt_after_first = 0;
    m.wdt_deadline = m.now + wdt_period_ns(); /* counts on, so further resets are seen */
}

static void wdt_feed_error(void)
{
    if (m.wdt_running) {
        m.wdt_feed_errors++;
        wdt_reset();
    }
    m.wdt_after_first = 0;
}

static void wdt_tick(void)
{
    if (m.wdt_running && m.now >= m.wdt_deadline) wdt_reset();
}

static void wdt_feed(uint32_t value)
{
    if (value == WDT_FEED_FIRST) {
        if (m.wdt_after_first) wdt_feed_error();
        if (!m.irq_masked && m.nvic_enabled) {
            m.wdt_unmasked_feeds++; /* an interrupt could split the sequence */
            wdt_feed_error();
            return;
        }
        m.wdt_after_first = 1;
        return;
    }
    if (value != WDT_FEED_SECOND || !m.wdt_after_first) {
        wdt_feed_error();
        return;
    }
    m.wdt_after_first = 0;
    if (!(*slot(WDT_MOD) & WDMOD_WDEN)) return;
    if (m.wdt_running) {
        const uint64_t gap = m.now - m.wdt_last_feed;
        if (gap > m.wdt_max_gap) m.wdt_max_gap = gap;
    }
    m.wdt_running = 1;
    m.wdt_feeds++;
    m.wdt_last_feed = m.now;
    m.wdt_deadline = m.now + wdt_period_ns();
}

/* ---- interrupts ---- */

static int uart_irq_pending(void)
{
    return powered(PCONP_UART0) && (m.uart_ier & IER_RBR) && rx_level() > 0 &&
           (m.nvic_enabled & (1u << IRQ_UART0));
}

static int timer_irq_pending(void)
{
    return powered(PCONP_TIM0) && (*slot(TIMER_IR(T0_BASE)) & IR_MR0) &&
           (m.nvic_enabled & (1u << IRQ_TIMER0));
}

static void service_irqs(void)
{
    int n;
    if (m.irq_masked || m.in_irq) return;
    m.in_irq = 1;
    for (n = 0; n < 8; ++n) {
        if (uart_irq_pending()) {
            UART0_IRQHandler();
        } else if (timer_irq_pending()) {
            TIMER0_IRQHandler();
        } else {
            break;
        }
    }
    m.in_irq = 0;
}

static int bus_busy(const bus_model_t *b);
static void step(bus_model_t *b);

/* Everything that happens with time: chips, host, timers, SI, pending STARTs. */
static void tick(void)
{
    int i;
    chip_clocks();
    host_tick();
    t0_tick();
    wdt_tick();
    for (i = 0; i < 2; ++i) {
        bus_model_t *b = &m.bus[i];
        if (b->si_at && m.now >= b->si_at) {
            b->con |= I2C_SI;
            b->si_at = 0;
        }
        if (b->start_pending && !bus_busy(b)) {
            b->start_pending = 0;
            step(b);
        }
    }
}

/* One register access: time passes, a pending interrupt is taken first (it
 * comes between two accesses), and an access between the watchdog's two feed
 * writes breaks the feed sequence. */
static void access(uint32_t addr, int feed_write)
{
    m.now += ACCESS_NS;
    tick();
    service_irqs();
    if (m.wdt_after_first && !(feed_write && addr == WDT_FEED)) wdt_feed_error();
}

static int bus_busy(const bus_model_t *b)
{
    return m.now < b->busy_until || !level(b->sda) || !level(b->scl);
}

/* A peripheral that PCONP powers down: reads 0, ignores writes. */
static int gated(uint32_t addr)
{
    if (addr >= U0_BASE && addr < U0_BASE + 0x40u) return !powered(PCONP_UART0);
    if (addr >= T0_BASE && addr < T0_BASE + 0x80u) return !powered(PCONP_TIM0);
    if (addr >= T1_BASE && addr < T1_BASE + 0x80u) return !powered(PCONP_TIM1);
    if (addr >= I2C1_BASE && addr < I2C1_BASE + 0x20u) return !powered(PCONP_I2C1);
    if (addr >= I2C2_BASE && addr < I2C2_BASE + 0x20u) return !powered(PCONP_I2C2);
    return 0;
}

uint32_t gfopt_mmio_read(uint32_t addr)
{
    uint32_t off;
    bus_model_t *b;
    access(addr, 0);
    if (gated(addr)) return 0;
    if ((b = bus_of(addr, &off)) != NULL) {
        if (off == 0x00u) return b->con;
        if (off == 0x04u) return (b->con & I2C_SI) ? b->status : I2C_ST_IDLE;
        if (off == 0x08u) return b->dat;
        return *slot(addr);
    }
    switch (addr) {
    case TIMER_TC(T1_BASE): {
        const uint32_t pr = *slot(TIMER_PR(T1_BASE));
        if (!(*slot(TIMER_TCR(T1_BASE)) & TCR_ENABLE)) return 0;
        return (uint32_t)((m.now - m.t1_zero) / (40u * (pr + 1u)));
    }
    case SC_PLL0STAT:
        return (m.pll_cfg & 0x00FF7FFFu) | ((m.pll_con & 1u) << 24) | ((m.pll_con & 2u) << 24) |
               ((m.pll_con & 1u) ? PLL0STAT_PLOCK : 0u);
    case SC_SCS:
        return *slot(SC_SCS) | ((*slot(SC_SCS) & SCS_OSCEN) ? SCS_OSCSTAT : 0u);
    case U0LSR:
        return (tx_fifo_level() == 0 ? LSR_THRE : 0u) | (rx_level() ? LSR_RDR : 0u);
    case U0RBR:
        if (*slot(U0LCR) & LCR_DLAB) return *slot(U0DLL);
        if (!rx_level()) return 0;
        return m.rx[m.rx_tail++ & 0xFFu];
    case U0IER:
        return (*slot(U0LCR) & LCR_DLAB) ? m.uart_dlm : m.uart_ier;
    case NVIC_ISER0:
        return m.nvic_enabled;
    case FIO0PIN: {
        uint32_t v = 0;
        uint8_t p;
        for (p = 0; p < 32; ++p) v |= (uint32_t)level(p) << p;
        return v;
    }
    case FIO0DIR:
        return m.gpio_dir;
    default:
        return *slot(addr);
    }
}

void gfopt_mmio_write(uint32_t addr, uint32_t value)
{
    uint32_t off, before[4];
    bus_model_t *b;
    access(addr, 1);
    if (m.n_log < 4096u) {
        m.log_addr[m.n_log] = addr;
        m.log_value[m.n_log++] = value;
    }
    if (gated(addr)) return;
    if ((b = bus_of(addr, &off)) != NULL) {
        if (off == 0x00u) { /* CONSET */
            const uint32_t was = b->con;
            b->con |= value & (I2C_AA | I2C_SI | I2C_STO | I2C_STA | I2C_EN);
            /* STO is carried out once SI is clear (set while SI is set, it waits). */
            if ((value & I2C_STO) && !(b->con & I2C_SI)) stop(b);
            if ((value & I2C_STA) && !(was & I2C_STA) && !(b->con & I2C_SI) && !b->master) {
                if (bus_busy(b)) {
                    b->start_pending = 1; /* sent when the bus is free */
                } else {
                    step(b);
                }
            }
        } else if (off == 0x18u) { /* CONCLR */
            const int si = (value & I2C_SI) && (b->con & I2C_SI);
            b->con &= ~(value & (I2C_AA | I2C_SI | I2C_STA | I2C_EN));
            if (value & I2C_STA) b->start_pending = 0;
            if (value & I2C_EN) {
                b->master = 0;
                b->target = -1;
                b->si_at = 0;
                b->status = I2C_ST_IDLE;
                b->hung = 0;
                b->start_pending = 0;
            }
            if (si) {
                if (b->con & I2C_STO) {
                    stop(b);
                } else {
                    step(b);
                }
            }
        } else if (off == 0x08u) {
            if (b->con & I2C_SI) b->dat = value & 0xFFu; /* I2DAT is written only while SI is set */
        } else {
            *slot(addr) = value;
        }
        return;
    }
    levels(before);
    switch (addr) {
    case FIO0DIR: m.gpio_dir = value; break;
    case FIO0SET: m.gpio_out |= value; break;
    case FIO0CLR: m.gpio_out &= ~value; break;
    case SC_PLL0CON: m.pll_con_pending = value; break;
    case SC_PLL0CFG: m.pll_cfg_pending = value; break;
    case SC_PLL0FEED:
        if (value == PLL0FEED_FIRST) {
            m.feed_state = 1;
        } else if (value == PLL0FEED_SECOND && m.feed_state == 1) {
            m.pll_con = m.pll_con_pending;
            m.pll_cfg = m.pll_cfg_pending;
            m.feed_state = 0;
        }
        break;
    case SC_RSID: *slot(SC_RSID) &= ~value; break; /* write 1 to clear */
    case U0THR:
        if (*slot(U0LCR) & LCR_DLAB) *slot(U0DLL) = value; else uart_tx((uint8_t)value);
        break;
    case U0IER:
        if (*slot(U0LCR) & LCR_DLAB) m.uart_dlm = value; else m.uart_ier = value;
        break;
    case U0FCR:
        if (value & FCR_RX_RESET) m.rx_tail = m.rx_head;
        break;
    case NVIC_ISER0: m.nvic_enabled |= value; break;
    case TIMER_TCR(T1_BASE):
        if (value & TCR_RESET) m.t1_zero = m.now;
        *slot(addr) = value;
        break;
    case TIMER_TCR(T0_BASE):
        *slot(addr) = value;
        if ((value & TCR_ENABLE) && !(value & TCR_RESET)) m.t0_next = m.now + t0_period_ns();
        break;
    case TIMER_IR(T0_BASE): *slot(addr) &= ~value; break; /* write 1 to clear */
    case WDT_FEED: wdt_feed(value); break;
    case WDT_MOD: *slot(addr) = (*slot(addr) & (WDMOD_WDEN | WDMOD_WDRESET)) | value; break;
    case WDT_CLKSEL: *slot(addr) = value & 3u; break;
    default:
        *slot(addr) = value;
        break;
    }
    gpio_changed(before);
}

void gfopt_cpu_event(int event)
{
    m.now += ACCESS_NS;
    if (m.n_events < 256u) {
        m.event_at[m.n_events] = m.n_log;
        m.events[m.n_events++] = event;
    }
    if (event == CPU_EVENT_IRQ_OFF) m.irq_masked = 1;
    if (event == CPU_EVENT_WFI && !uart_irq_pending() && !timer_irq_pending()) {
        /* Sleep until the next event: a byte from the host, a timer match, a byte sent. */
        uint64_t next = m.now + 1000000u;
        if (m.host_byte_ns && host_may_send(m.host_frame) && m.host_next_at + m.host_byte_ns < next)
            next = m.host_next_at + m.host_byte_ns;
        if (t0_running() && m.t0_next < next) next = m.t0_next;
        if (m.tx_tail != m.tx_head && m.tx_done[m.tx_tail & 63u] < next)
            next = m.tx_done[m.tx_tail & 63u];
        if (next > m.now) m.now = next;
    }
    tick();
    if (event == CPU_EVENT_IRQ_ON) {
        m.irq_masked = 0;
        service_irqs();
    }
}

int cortexm_take_fault_record(cortexm_fault_record_t *out)
{
    const int valid = m.fault.magic == CORTEXM_FAULT_MAGIC;
    *out = m.fault;
    m.fault.magic = 0;
    return valid;
}

/* ---- the model's own interface (tests, through ctypes) ---- */

void model_reset(uint32_t rsid);
void model_reset(uint32_t rsid)
{
    int i;
    memset(&m, 0, sizeof m);
    m.bus[0].base = I2C1_BASE;
    m.bus[0].power = PCONP_I2C1;
    m.bus[0].sda = 0;
    m.bus[0].scl = 1;
    m.bus[0].func = PIN_FUNC_ALT3;
    m.bus[1].base = I2C2_BASE;
    m.bus[1].power = PCONP_I2C2;
    m.bus[1].sda = 10;
    m.bus[1].scl = 11;
    m.bus[1].func = PIN_FUNC_ALT2;
    *slot(SC_PCONP) = PCONP_RESET;
    *slot(U0FDR) = 0x10u;
    *slot(WDT_TC) = 0xFFu;
    for (i = 0; i < 2; ++i) {
        m.bus[i].target = -1;
        m.bus[i].status = I2C_ST_IDLE;
    }
    for (i = 0; i < CHIPS; ++i) chip_defaults(&m.chip[i], 0);
    *slot(SC_RSID) = rsid;
}

void model_fault(int chip, int kind, int a, int b);
void model_fault(int chip, int kind, int a, int b)
{
    chip_t *c = &m.chip[chip];
    switch (kind) {
    case FAULT_NACK_ADDR: c->nack_addr = a; break;
    case FAULT_NACK_DATA: c->nack_data = a; break;
    case FAULT_STALL: c->stall = a; break;
    case FAULT_DEVID: c->regs[0] = (uint8_t)a; break;
    case FAULT_RESET_IN_READ: c->reset_at = a; c->hold_clocks = b; break;
    case FAULT_ARBITRATION: c->arb = a; break;
    case FAULT_BUS_ERROR: c->bus_error = a; break;
    case FAULT_STRETCH: c->stretch_ns = (uint32_t)a * 1000u; c->stretch_bytes = b; break;
    case FAULT_BUSY: m.bus[chip / 2].busy_until = m.now + (uint64_t)a * 1000u; break;
    default: break;
    }
}

/* A new sample in the chip's data registers (measuring or not). */
void model_sample(int chip, int x, int y, int z);
void model_sample(int chip, int x, int y, int z)
{
    const int16_t xyz[3] = {(int16_t)x, (int16_t)y, (int16_t)z};
    new_sample(&m.chip[chip], xyz);
}

/* A sample that arrives `after_ns` of model time from now (the chip's own clock). */
void model_sample_after(int chip, int x, int y, int z, uint64_t after_ns);
void model_sample_after(int chip, int x, int y, int z, uint64_t after_ns)
{
    chip_t *c = &m.chip[chip];
    c->next_xyz[0] = (int16_t)x;
    c->next_xyz[1] = (int16_t)y;
    c->next_xyz[2] = (int16_t)z;
    c->sample_at = m.now + after_ns;
}

void model_chip_set(int chip, int reg, int value);
void model_chip_set(int chip, int reg, int value) { m.chip[chip].regs[reg & 0x3F] = (uint8_t)value; }
int model_chip_reg(int chip, int reg);
int model_chip_reg(int chip, int reg) { return m.chip[chip].regs[reg & 0x3F]; }
int model_sda_held(int chip);
int model_sda_held(int chip) { return m.chip[chip].holding_sda; }
uint64_t model_now_ns(void);
uint64_t model_now_ns(void) { return m.now; }
uint32_t model_reg(uint32_t addr);
uint32_t model_reg(uint32_t addr) { return *slot(addr); }
void model_uart_rx(uint8_t byte);
void model_uart_rx(uint8_t byte) { uart_rx_byte(byte); }

/* Time passes with the core doing nothing (a stalled main loop). */
void model_advance_ns(uint64_t ns);
void model_advance_ns(uint64_t ns)
{
    const uint64_t end = m.now + ns;
    while (m.now < end) {
        m.now = m.now + 1000u < end ? m.now + 1000u : end;
        tick();
    }
}

/* Each chip takes a new sample every period_ns of model time (its own clock). */
void model_chip_clock(uint64_t period_ns);
void model_chip_clock(uint64_t period_ns)
{
    m.chip_period_ns = period_ns;
    m.chip_next_at = m.now + period_ns;
}

/* The paced host: `frames` frames (frame k is data[start[k] .. start[k + 1])),
 * the first `preamble` sent at once, then frame preamble + k once an ACK came
 * and fewer than k + 1 - window estimates are missing: a window of `window`
 * samples in flight, as the harness keeps. Bytes go back to back at `baud`
 * 8N1. The buffers must outlive the stream. frames 0: the host only listens. */
void model_host_stream(const uint8_t *data, const uint32_t *start, unsigned frames,
                       unsigned preamble, unsigned window, uint32_t baud);
void model_host_stream(const uint8_t *data, const uint32_t *start, unsigned frames,
                       unsigned preamble, unsigned window, uint32_t baud)
{
    m.host_data = data;
    m.host_start = start;
    m.host_frames = frames;
    m.host_preamble = preamble;
    m.host_window = window;
    m.host_frame = m.host_pos = 0;
    m.host_byte_ns = (uint64_t)(10.0 * 1e9 / baud + 0.5);
    m.host_next_at = m.now;
    m.host_estimates = m.host_measured = m.host_acks = m.host_bad = m.host_other = 0;
    m.host_acked = 0;
    gfopt_decoder_init(&m.host_dec);
}

/* out: estimates in order, MEASURED frames, ACKs, corrupt blocks, other frames,
 * receive FIFO overruns, bytes the transmit FIFO refused, frames sent by the host. */
void model_host_counts(uint32_t out[8]);
void model_host_counts(uint32_t out[8])
{
    out[0] = m.host_estimates;
    out[1] = m.host_measured;
    out[2] = m.host_acks;
    out[3] = m.host_bad;
    out[4] = m.host_other;
    out[5] = m.rx_overruns;
    out[6] = m.tx_lost;
    out[7] = m.host_frame;
}

/* out: feeds, resets (timeouts and feed errors), feed errors, feeds begun with
 * interrupts enabled, longest gap between feeds (ns), period (ns), time now (ns). */
void model_watchdog(uint64_t out[7]);
void model_watchdog(uint64_t out[7])
{
    out[0] = m.wdt_feeds;
    out[1] = m.wdt_resets;
    out[2] = m.wdt_feed_errors;
    out[3] = m.wdt_unmasked_feeds;
    out[4] = m.wdt_max_gap;
    out[5] = wdt_period_ns();
    out[6] = m.now;
}
void model_set_fault_record(uint32_t code, uint32_t pc);
void model_set_fault_record(uint32_t code, uint32_t pc)
{
    m.fault.magic = CORTEXM_FAULT_MAGIC;
    m.fault.code = code;
    m.fault.pc = pc;
}
/* Writes in order and CPU events with the write count at which they happened. */
unsigned model_log(uint32_t **addr, uint32_t **value);
unsigned model_log(uint32_t **addr, uint32_t **value)
{
    *addr = m.log_addr;
    *value = m.log_value;
    return m.n_log;
}
unsigned model_events(int **events, uint32_t **at);
unsigned model_events(int **events, uint32_t **at)
{
    *events = m.events;
    *at = m.event_at;
    return m.n_events;
}
