/* NXP LPC1768 board: UART0 on P0.2/P0.3 (interrupt-driven receive ring), four
 * ADXL345 on I2C1 and I2C2 (0x53 and 0x1D on each), TIMER0 at the sample rate.
 * Clocks come from SystemInit (startup_lpc1768.c): CCLK 100 MHz, PCLK 25 MHz. */
#include "gfopt_board.h"
#include "gfopt_layout.h"
#include "gfopt_protocol.h"

#include "adxl345.h"
#include "lpc1768_baud.h"
#include "lpc1768_i2c.h"

#ifndef GFOPT_UART_BAUD
#define GFOPT_UART_BAUD 115200u
#endif
#define PCLK_HZ 25000000u

#define PINSEL0 (*(volatile uint32_t *)0x4002C000u)
#define PCONP (*(volatile uint32_t *)0x400FC0C4u)
#define NVIC_ISER0 (*(volatile uint32_t *)0xE000E100u)

#define U0_BASE 0x4000C000u
#define U0RBR (*(volatile uint32_t *)(U0_BASE + 0x00u))
#define U0THR (*(volatile uint32_t *)(U0_BASE + 0x00u))
#define U0DLL (*(volatile uint32_t *)(U0_BASE + 0x00u))
#define U0DLM (*(volatile uint32_t *)(U0_BASE + 0x04u))
#define U0IER (*(volatile uint32_t *)(U0_BASE + 0x04u))
#define U0FCR (*(volatile uint32_t *)(U0_BASE + 0x08u))
#define U0LCR (*(volatile uint32_t *)(U0_BASE + 0x0Cu))
#define U0LSR (*(volatile uint32_t *)(U0_BASE + 0x14u))
#define U0FDR (*(volatile uint32_t *)(U0_BASE + 0x28u))
#define LSR_RDR 0x01u
#define LSR_THRE 0x20u

#define T0_BASE 0x40004000u
#define T0IR (*(volatile uint32_t *)(T0_BASE + 0x00u))
#define T0TCR (*(volatile uint32_t *)(T0_BASE + 0x04u))
#define T0PR (*(volatile uint32_t *)(T0_BASE + 0x0Cu))
#define T0MCR (*(volatile uint32_t *)(T0_BASE + 0x14u))
#define T0MR0 (*(volatile uint32_t *)(T0_BASE + 0x18u))

#define IRQ_TIMER0 1u
#define IRQ_UART0 5u

/* Receive ring: at 115200 baud the host's window of frames arrives while the
 * main loop is busy sending, so reception cannot wait for it. */
#define RX_RING 1024u
static volatile uint8_t rx_ring[RX_RING];
static volatile uint32_t rx_head, rx_tail;
static volatile uint8_t sample_due;
static uint8_t chips_present;
static gfopt_chip_stats_t chip_stats[GFOPT_NUM_CHIPS];

void UART0_IRQHandler(void)
{
    while (U0LSR & LSR_RDR) {
        uint8_t byte = (uint8_t)U0RBR;
        uint32_t next = (rx_head + 1u) & (RX_RING - 1u);
        if (next != rx_tail) { /* on overflow the byte is dropped; CRC catches it */
            rx_ring[rx_head] = byte;
            rx_head = next;
        }
    }
}

void TIMER0_IRQHandler(void)
{
    T0IR = 1u;
    sample_due = 1u;
}

static void uart_set_baud(uint32_t baud)
{
    uint32_t dl, div_add, mul;
    (void)lpc_uart_divisors(PCLK_HZ, baud, &dl, &div_add, &mul);
    U0LCR = 0x83u; /* DLAB, 8 data bits, no parity, 1 stop bit */
    U0DLL = dl & 0xFFu;
    U0DLM = dl >> 8;
    U0FDR = (mul << 4) | div_add;
    U0LCR = 0x03u;
}

static void uart_init(void)
{
    PCONP |= (1u << 3);
    PINSEL0 = (PINSEL0 & ~(0xFu << 4)) | (0x5u << 4); /* P0.2 TXD0, P0.3 RXD0 */
    uart_set_baud(GFOPT_UART_BAUD);
    U0FCR = 0x07u; /* FIFOs on and cleared, receive trigger at 1 byte */
    U0IER = 0x01u; /* receive-data interrupt */
    NVIC_ISER0 = (1u << IRQ_UART0);
}

static void timer_init(float rate_hz)
{
    PCONP |= (1u << 1);
    T0TCR = 2u; /* reset */
    T0PR = 0u;
    T0MR0 = (uint32_t)((float)PCLK_HZ / rate_hz + 0.5f) - 1u;
    T0MCR = 3u; /* interrupt and reset on MR0 */
    T0TCR = 1u;
    NVIC_ISER0 = (1u << IRQ_TIMER0);
}

static uint8_t chip_address(unsigned chip) { return (chip & 1u) ? ADXL345_ADDR_HIGH : ADXL345_ADDR_LOW; }

void board_init(void)
{
    unsigned chip;
    uint8_t rate_code = adxl345_rate_code(GFOPT_SAMPLE_RATE_HZ);
    uart_init();
    lpc_i2c_init(0);
    lpc_i2c_init(1);
    chips_present = 0u;
    for (chip = 0; chip < GFOPT_NUM_CHIPS; ++chip) {
        if (adxl345_init(chip / 2u, chip_address(chip), rate_code) == 0) {
            chips_present |= (uint8_t)(1u << chip);
        }
    }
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
        while (!(U0LSR & LSR_THRE)) {
        }
        U0THR = data[i];
    }
}

void board_idle(void)
{
    __asm volatile("wfi");
}

uint8_t board_id(void) { return GFOPT_BOARD_LPC1768; }
uint8_t board_chip_count(void) { return GFOPT_NUM_CHIPS; }
uint8_t board_chips_present(void) { return chips_present; }

int board_sample_due(void)
{
    if (sample_due) {
        sample_due = 0u;
        return 1;
    }
    return 0;
}

uint8_t board_read_sensors(int16_t *counts)
{
    int16_t raw[GFOPT_NUM_CHIPS][3];
    unsigned chip, i;
    uint8_t read = 0;
    for (chip = 0; chip < GFOPT_NUM_CHIPS; ++chip) {
        if (adxl345_read(chip / 2u, chip_address(chip), raw[chip]) == 0) {
            read |= (uint8_t)(1u << chip);
        } else {
            chip_stats[chip].errors++;
        }
    }
    for (i = 0; i < GFOPT_NUM_SENSORS; ++i) {
        const gfopt_channel_t *ch = &gfopt_chip_map[i];
        if (read & (1u << ch->chip)) {
            counts[i] = (int16_t)(ch->sign * raw[ch->chip][ch->axis]);
        }
    }
    return read;
}

const gfopt_chip_stats_t *board_chip_stats(unsigned chip) { return &chip_stats[chip]; }

void board_reset_info(gfopt_reset_info_t *info)
{
    info->cause = 0;
    info->fault = GFOPT_FAULT_NONE;
    info->fault_pc = 0;
}

void board_watchdog_feed(void) {}
