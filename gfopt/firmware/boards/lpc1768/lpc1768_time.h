/* Microseconds on the LPC1768: TIMER1 free-running at 1 MHz (PCLK / 25). */
#ifndef LPC1768_TIME_H
#define LPC1768_TIME_H

#include <stdint.h>

#define LPC_PCLK_HZ 25000000u

void lpc_time_init(void);
/* Microseconds since lpc_time_init (wraps after about 71 minutes). */
uint32_t lpc_micros(void);
/* Busy-wait `us` microseconds. */
void lpc_delay_us(uint32_t us);

#endif
