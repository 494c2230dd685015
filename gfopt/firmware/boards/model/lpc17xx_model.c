/* A register-level model of the LPC17xx peripherals the LPC1768 board uses,
 * with ADXL345 models on its two I2C buses: the host build of the real
 * drivers (GFOPT_MMIO_MODEL, regs/lpc17xx_mmio.h) runs against it.
 *
 * This is a model, not the chip: it follows UM10360's I2C master state machine
 * (status codes, SI, STA/STO/AA), open-drain SDA/SCL with GPIO control of the
 * pins, TIMER1's count of PCLK / (PR + 1), PLL0's feed sequence and lock,
 * UART0's line status, and the ADXL345 register map (DEVID, auto-increment,
 * DATA_READY and OVERRUN in INT_SOURCE). Model time advances 250 ns per
 * register access; an I2C byte takes 25 us. Faults per chip: NACK the address
 * or data, stall (no bus event ever), a wrong DEVID, and a reset during a read
 * that leaves the chip holding SDA low until it has seen some SCL clocks. */
#include <stdint.h>
#include <string.h>

#include "cortexm_handlers.h"
#include "regs/lpc17xx_gpio.h"
#include "regs/lpc17xx_i2c.h"
#include "regs/lpc17xx_mmio.h"
#include "regs/lpc17xx_pinsel.h"
#include "regs/lpc17xx_sc.h"
#include "regs/lpc17xx_timer.h"
#include "regs/lpc17xx_uart.h"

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
    uint32_t transactions;
    uint64_t sample_at; /* a scheduled sample arrives at this model time (0: none) */
    int16_t next_xyz[3];
} chip_t;

typedef struct {
    uint32_t base;
    uint8_t sda, scl, func;
    uint32_t con, dat, status;
    uint64_t si_at; /* SI rises at this time (0: not pending) */
    int master;     /* a START has been sent */
    int target;     /* chip addressed, -1 none */
    int hung;       /* a stalled chip or held SDA: no event ever */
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
    b->status = status;
    b->si_at = m.now + BYTE_NS;
}

/* The peripheral's next action once SI is cleared (or STA set while idle). */
static void step(bus_model_t *b)
{
    chip_t *c = b->target >= 0 ? &m.chip[b->target] : NULL;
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
        if (t == NULL || take(&t->nack_addr)) {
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
}

uint32_t gfopt_mmio_read(uint32_t addr)
{
    uint32_t off;
    bus_model_t *b;
    m.now += ACCESS_NS;
    chip_clocks();
    if ((b = bus_of(addr, &off)) != NULL) {
        if (b->si_at && m.now >= b->si_at) {
            b->con |= I2C_SI;
            b->si_at = 0;
        }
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
        return LSR_THRE | (m.rx_head != m.rx_tail ? LSR_RDR : 0u);
    case U0RBR:
        if (*slot(U0LCR) & LCR_DLAB) return *slot(U0DLL);
        if (m.rx_head == m.rx_tail) return 0;
        return m.rx[m.rx_tail++ & 0xFFu];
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
    m.now += ACCESS_NS;
    if (m.n_log < 4096u) {
        m.log_addr[m.n_log] = addr;
        m.log_value[m.n_log++] = value;
    }
    if ((b = bus_of(addr, &off)) != NULL) {
        if (off == 0x00u) { /* CONSET */
            const uint32_t was = b->con;
            b->con |= value & (I2C_AA | I2C_SI | I2C_STO | I2C_STA | I2C_EN);
            if (value & I2C_STO) stop(b);
            if ((value & I2C_STA) && !(was & I2C_STA) && !(b->con & I2C_SI) && !b->master) {
                step(b);
            }
        } else if (off == 0x18u) { /* CONCLR */
            const int si = (value & I2C_SI) && (b->con & I2C_SI);
            b->con &= ~(value & (I2C_AA | I2C_SI | I2C_STA | I2C_EN));
            if (value & I2C_EN) {
                b->master = 0;
                b->target = -1;
                b->si_at = 0;
                b->status = I2C_ST_IDLE;
                b->hung = 0;
            }
            if (si && !(b->con & I2C_STO)) step(b);
        } else if (off == 0x08u) {
            b->dat = value & 0xFFu;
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
    case U0THR:
        if (*slot(U0LCR) & LCR_DLAB) *slot(U0DLL) = value; else m.tx_count++;
        break;
    case TIMER_TCR(T1_BASE):
        if (value & TCR_RESET) m.t1_zero = m.now;
        *slot(addr) = value;
        break;
    default:
        *slot(addr) = value;
        break;
    }
    gpio_changed(before);
}

void gfopt_cpu_event(int event)
{
    m.now += ACCESS_NS;
    if (event == CPU_EVENT_IRQ_OFF) m.irq_masked = 1;
    if (event == CPU_EVENT_IRQ_ON) m.irq_masked = 0;
    if (m.n_events < 256u) {
        m.event_at[m.n_events] = m.n_log;
        m.events[m.n_events++] = event;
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
    m.bus[0].sda = 0;
    m.bus[0].scl = 1;
    m.bus[1].base = I2C2_BASE;
    m.bus[1].sda = 10;
    m.bus[1].scl = 11;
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
void model_uart_rx(uint8_t byte) { m.rx[m.rx_head++ & 0xFFu] = byte; }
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
