/* LPC17xx UART0 (UM10360 chapter 14, 16550-style). */
#ifndef LPC17XX_UART_H
#define LPC17XX_UART_H

#define U0_BASE 0x4000C000u
#define U0RBR (U0_BASE + 0x00u) /* DLAB 0, read */
#define U0THR (U0_BASE + 0x00u) /* DLAB 0, write */
#define U0DLL (U0_BASE + 0x00u) /* DLAB 1 */
#define U0DLM (U0_BASE + 0x04u) /* DLAB 1 */
#define U0IER (U0_BASE + 0x04u) /* DLAB 0 */
#define U0FCR (U0_BASE + 0x08u)
#define U0LCR (U0_BASE + 0x0Cu)
#define U0LSR (U0_BASE + 0x14u)
#define U0FDR (U0_BASE + 0x28u)

/* LCR */
#define LCR_WORD_8BIT 3u
#define LCR_STOP_1BIT 0u
#define LCR_NO_PARITY 0u
#define LCR_DLAB (1u << 7)
#define LCR_8N1 (LCR_WORD_8BIT | LCR_STOP_1BIT | LCR_NO_PARITY)
/* FCR */
#define FCR_FIFO_ENABLE (1u << 0)
#define FCR_RX_RESET (1u << 1)
#define FCR_TX_RESET (1u << 2)
#define FCR_RX_TRIGGER_1 (0u << 6)
/* IER */
#define IER_RBR (1u << 0)
/* LSR */
#define LSR_RDR (1u << 0)
#define LSR_THRE (1u << 5)
/* Divisor latch bytes */
#define DLL_OF(dl) ((uint32_t)(dl) & 0xFFu)
#define DLM_OF(dl) ((uint32_t)(dl) >> 8)
/* FDR */
#define FDR_DIVADDVAL(d) ((uint32_t)(d))
#define FDR_MULVAL(m) ((uint32_t)(m) << 4)

#endif /* LPC17XX_UART_H */
