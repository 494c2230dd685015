/* QEMU mps2-an385 board: Cortex-M3 with a CMSDK APB UART0 standing in for the
 * LPC1768's UART0. Polled; QEMU holds bytes back while the one-byte receive
 * buffer is full, so none are lost. */
#include "gfopt_board.h"
#include "gfopt_protocol.h"

#define UART0_BASE 0x40004000u
#define UART_DATA (*(volatile uint32_t *)(UART0_BASE + 0x00u))
#define UART_STATE (*(volatile uint32_t *)(UART0_BASE + 0x04u))
#define UART_CTRL (*(volatile uint32_t *)(UART0_BASE + 0x08u))
#define UART_BAUDDIV (*(volatile uint32_t *)(UART0_BASE + 0x10u))
#define STATE_TX_FULL 0x1u
#define STATE_RX_FULL 0x2u
#define CTRL_TX_EN 0x1u
#define CTRL_RX_EN 0x2u

/* The AN385 peripheral clock. */
#define APB_CLOCK_HZ 25000000u
#ifndef GFOPT_UART_BAUD
#define GFOPT_UART_BAUD 115200u
#endif

void board_init(void)
{
    UART_BAUDDIV = APB_CLOCK_HZ / GFOPT_UART_BAUD;
    UART_CTRL = CTRL_TX_EN | CTRL_RX_EN;
}

int board_read_byte(void)
{
    if (UART_STATE & STATE_RX_FULL) {
        return (int)(UART_DATA & 0xFFu);
    }
    return -1;
}

void board_write(const uint8_t *data, size_t len)
{
    size_t i;
    for (i = 0; i < len; ++i) {
        while (UART_STATE & STATE_TX_FULL) {
        }
        UART_DATA = data[i];
    }
}

/* The UART is polled (no interrupt would end a wait for interrupt). */
void board_idle(void) {}

static const gfopt_chip_stats_t no_chip;

uint8_t board_id(void) { return GFOPT_BOARD_QEMU; }
uint8_t board_chip_count(void) { return 0; }
uint8_t board_chips_present(void) { return 0; }
int board_sample_due(void) { return 0; }
uint8_t board_read_sensors(int16_t *counts)
{
    (void)counts;
    return 0;
}
const gfopt_chip_stats_t *board_chip_stats(unsigned chip)
{
    (void)chip;
    return &no_chip;
}
void board_reset_info(gfopt_reset_info_t *info)
{
    info->cause = 0; /* the AN385 has no reset-source register */
    info->fault = GFOPT_FAULT_NONE;
    info->fault_pc = 0;
}
void board_watchdog_feed(void) {}
