/* NXP LPC1768 board: UART0 on P0.2/P0.3 (interrupt-driven receive ring), four
 * ADXL345 on I2C1 and I2C2 (0x53 and 0x1D on each), TIMER0 at the sample rate,
 * TIMER1 as the microsecond clock, the watchdog fed from the main loop.
 * Clocks come from SystemInit (lpc1768_clock.c): CCLK 100 MHz, PCLK 25 MHz. */
#include "gfopt_app.h"
#include "gfopt_board.h"
#include "gfopt_layout.h"
#include "gfopt_protocol.h"
#include "gfopt_sensor_board.h"

#include "cortexm_handlers.h"
#include "lpc1768_baud.h"
#include "lpc1768_i2c.h"
#include "lpc1768_time.h"
#include "cortexm_scb.h"
#include "regs/lpc17xx_mmio.h"
#include "regs/lpc17xx_pinsel.h"
#include "regs/lpc17xx_sc.h"
#include "regs/lpc17xx_timer.h"
#include "regs/lpc17xx_uart.h"
#include "regs/lpc17xx_wdt.h"

#ifndef GFOPT_UART_BAUD
#define GFOPT_UART_BAUD 115200u
#endif

/* Sensor mode sends a MEASURED frame (chips u8 + N int16) and an ESTIMATE
 * frame (flags u8 + 9 f32) per sample; each wire frame is its body plus CRC,
 * one COBS byte and two delimiters, 10 bits per byte at 8N1. The UART must
 * carry them at the sample rate (gfopt.firmware refuses such a build first). */
#define WIRE_BYTES(payload) (3u + (payload) + 2u + 1u + 2u)
#define SAMPLE_WIRE_BITS \
    (10u * (WIRE_BYTES(1u + 2u * GFOPT_NUM_SENSORS) + WIRE_BYTES(37u)))
/* (A compile-time backstop; the rate rounded down, as C's constant expressions allow.) */
typedef char gfopt_baud_carries_the_sample_rate
    [(GFOPT_UART_BAUD >= SAMPLE_WIRE_BITS * (unsigned long)(GFOPT_SAMPLE_RATE_HZ)) ? 1 : -1];

#define UART0_PINS (PIN_FIELD(2u) | PIN_FIELD(3u))
#define UART0_FUNC (PIN_FUNC(2u, PIN_FUNC_ALT1) | PIN_FUNC(3u, PIN_FUNC_ALT1))
#define IRQ_TIMER0 1u
#define IRQ_UART0 5u
#define WATCHDOG_US 250000u /* a main loop pass takes at most one sample period */
#define US_PER_S 1000000.0f
#define SYNC_WAIT_FRACTION 8.0f

/* Receive ring: at 115200 baud the host's window of frames arrives while the
 * main loop is busy sending, so reception cannot wait for it. It holds a whole
 * window of sample frames (32 x 33 bytes for N = 12: more than 1 KB) and a
 * probe (8 bytes) per sample besides. */
#define RX_RING 2048u
typedef char gfopt_rx_ring_holds_the_window
    [(RX_RING >= GFOPT_APP_RX_WINDOW * (WIRE_BYTES(1u + 2u * GFOPT_NUM_SENSORS) + 8u)) ? 1 : -1];
static volatile uint8_t rx_ring[RX_RING];
static volatile uint32_t rx_head, rx_tail;
/* Bytes dropped because the ring was full (the CRC then rejects their frame). */
volatile uint32_t lpc_uart_rx_dropped;
static gfopt_reset_info_t reset_info;

void UART0_IRQHandler(void);
void TIMER0_IRQHandler(void);

void UART0_IRQHandler(void)
{
    while (MMIO_READ(U0LSR) & LSR_RDR) {
        uint8_t byte = (uint8_t)MMIO_READ(U0RBR);
        uint32_t next = (rx_head + 1u) & (RX_RING - 1u);
        if (next != rx_tail) { /* on overflow the byte is dropped; CRC catches it */
            rx_ring[rx_head] = byte;
            rx_head = next;
        } else {
            lpc_uart_rx_dropped++;
        }
    }
}

void TIMER0_IRQHandler(void)
{
    MMIO_WRITE(TIMER_IR(T0_BASE), IR_MR0);
    if (gfopt_board_sample_due) {
        gfopt_board_sample_overruns++; /* the last period's sample is not taken yet */
    }
    gfopt_board_sample_due = 1u;
}

static void uart_init(void)
{
    uint32_t dl, div_add, mul;
    MMIO_SET(SC_PCONP, PCONP_UART0);
    MMIO_FIELD(PINSEL0, UART0_PINS, UART0_FUNC); /* P0.2 TXD0, P0.3 RXD0 */
    (void)lpc_uart_divisors(LPC_PCLK_HZ, GFOPT_UART_BAUD, &dl, &div_add, &mul);
    MMIO_WRITE(U0LCR, LCR_DLAB | LCR_8N1);
    MMIO_WRITE(U0DLL, DLL_OF(dl));
    MMIO_WRITE(U0DLM, DLM_OF(dl));
    MMIO_WRITE(U0FDR, FDR_MULVAL(mul) | FDR_DIVADDVAL(div_add));
    MMIO_WRITE(U0LCR, LCR_8N1);
    MMIO_WRITE(U0FCR, FCR_FIFO_ENABLE | FCR_RX_RESET | FCR_TX_RESET | FCR_RX_TRIGGER_1);
    MMIO_WRITE(U0IER, IER_RBR);
    MMIO_WRITE(NVIC_ISER0, 1u << IRQ_UART0);
}

static void timer_init(float rate_hz)
{
    MMIO_SET(SC_PCONP, PCONP_TIM0);
    MMIO_WRITE(TIMER_TCR(T0_BASE), TCR_RESET);
    MMIO_WRITE(TIMER_PR(T0_BASE), 0u);
    MMIO_WRITE(TIMER_MR0(T0_BASE), (uint32_t)((float)LPC_PCLK_HZ / rate_hz + 0.5f) - 1u);
    MMIO_WRITE(TIMER_MCR(T0_BASE), MCR_MR0_INTERRUPT | MCR_MR0_RESET);
    MMIO_WRITE(TIMER_TCR(T0_BASE), TCR_ENABLE);
    MMIO_WRITE(NVIC_ISER0, 1u << IRQ_TIMER0);
}

static void watchdog_init(void)
{
    MMIO_WRITE(WDT_CLKSEL, WDCLKSEL_IRC);
    MMIO_WRITE(WDT_TC, WATCHDOG_US * WDT_COUNTS_PER_US);
    MMIO_WRITE(WDT_MOD, WDMOD_WDEN | WDMOD_WDRESET);
    board_watchdog_feed(); /* the first feed starts it */
}

/* Why this boot happened: RSID (then cleared), and a fault handler's record. */
static void read_reset_cause(void)
{
    cortexm_fault_record_t fault;
    const uint32_t rsid = MMIO_READ(SC_RSID);
    reset_info.cause = (uint8_t)(rsid & RSID_ALL);
    MMIO_WRITE(SC_RSID, RSID_ALL);
    if (cortexm_take_fault_record(&fault)) {
        reset_info.cause |= GFOPT_RESET_FAULT;
        reset_info.fault = (uint8_t)fault.code;
        reset_info.fault_pc = fault.pc;
    }
}

static int bus_read(void *ctx, uint8_t addr, uint8_t reg, uint8_t *data, size_t len)
{
    return lpc_i2c_read_regs((unsigned)(uintptr_t)ctx, addr, reg, data, len);
}

static int bus_write(void *ctx, uint8_t addr, uint8_t reg, uint8_t value)
{
    return lpc_i2c_write_reg((unsigned)(uintptr_t)ctx, addr, reg, value);
}

static const adxl345_bus_t buses[2] = {
    {bus_read, bus_write, (void *)(uintptr_t)0u},
    {bus_read, bus_write, (void *)(uintptr_t)1u},
};

void board_init(void)
{
    MMIO_SET(SCB_SHCSR, SHCSR_FAULTS_ENABLE);
    read_reset_cause();
    watchdog_init();
    lpc_time_init();
    uart_init();
    (void)lpc_i2c_init(0);
    (void)lpc_i2c_init(1);
    (void)gfopt_sensors_init(&gfopt_board_sensors, GFOPT_NUM_CHIPS, buses,
                             adxl345_rate_code(GFOPT_SAMPLE_RATE_HZ));
    /* Wait up to an eighth of a period for a chip's sample rather than read it twice. */
    gfopt_sensors_sync(&gfopt_board_sensors, lpc_micros,
                       (uint32_t)(US_PER_S / GFOPT_SAMPLE_RATE_HZ / SYNC_WAIT_FRACTION));
    timer_init(GFOPT_SAMPLE_RATE_HZ);
}

int board_read_byte(void)
{
    uint8_t byte;
    if (rx_tail == rx_head) {
        return -1;
    }
    byte = rx_ring[rx_tail];
    rx_tail = (rx_tail + 1u) & (RX_RING - 1u);
    return byte;
}

void board_write(const uint8_t *data, size_t len)
{
    size_t i;
    for (i = 0; i < len; ++i) {
        while (!(MMIO_READ(U0LSR) & LSR_THRE)) {
        }
        MMIO_WRITE(U0THR, data[i]);
    }
}

/* Interrupts off, check, wait, interrupts on: an interrupt that arrives after
 * the check stays pending, and a pending interrupt ends WFI even while masked,
 * so the main loop never sleeps on work that has arrived. */
void board_idle(void)
{
    CPU_IRQ_OFF();
    if (rx_tail == rx_head && !gfopt_board_sample_due) {
        CPU_WFI();
    }
    CPU_IRQ_ON();
}

void board_watchdog_feed(void)
{
    CPU_IRQ_OFF(); /* the feed sequence must not be split by another APB access */
    MMIO_WRITE(WDT_FEED, WDT_FEED_FIRST);
    MMIO_WRITE(WDT_FEED, WDT_FEED_SECOND);
    CPU_IRQ_ON();
}

uint8_t board_id(void) { return GFOPT_BOARD_LPC1768; }
void board_reset_info(gfopt_reset_info_t *info) { *info = reset_info; }
