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

void board_idle(void) {}
uint8_t board_id(void) { return GFOPT_BOARD_QEMU; }
int board_has_sensors(void) { return 0; }
int board_sample_due(void) { return 0; }
int board_read_sensors(int16_t *counts)
{
    (void)counts;
    return -1;
}
