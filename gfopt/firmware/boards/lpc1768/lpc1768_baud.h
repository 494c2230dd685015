/* UART divisors of the LPC17xx (UM10360 14.4.12), kept free of registers so
 * that the host can test them. */
#ifndef LPC1768_BAUD_H
#define LPC1768_BAUD_H

#include <stdint.h>

/* Divisor latch dl and fractional divider (div_add, mul) whose baud rate
 * pclk / (16 * dl * (1 + div_add / mul)) is closest to baud; returns the
 * absolute error in baud. Constraints: 1 <= mul <= 15, 0 <= div_add < mul,
 * dl >= 3 when div_add > 0 (1 otherwise), dl <= 65535. */
uint32_t lpc_uart_divisors(uint32_t pclk, uint32_t baud, uint32_t *dl, uint32_t *div_add,
                           uint32_t *mul);

#endif
