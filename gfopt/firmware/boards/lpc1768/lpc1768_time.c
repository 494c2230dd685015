/* Microseconds on the LPC1768 (see lpc1768_time.h). */
#include "lpc1768_time.h"

#include "regs/lpc17xx_mmio.h"
#include "regs/lpc17xx_sc.h"
#include "regs/lpc17xx_timer.h"

#define US_PER_S 1000000u

void lpc_time_init(void)
{
    MMIO_SET(SC_PCONP, PCONP_TIM1);
    MMIO_WRITE(TIMER_TCR(T1_BASE), TCR_RESET);
    MMIO_WRITE(TIMER_PR(T1_BASE), TIMER_PRESCALE(LPC_PCLK_HZ, US_PER_S));
    MMIO_WRITE(TIMER_MCR(T1_BASE), 0u);
    MMIO_WRITE(TIMER_TCR(T1_BASE), TCR_ENABLE);
}

uint32_t lpc_micros(void) { return MMIO_READ(TIMER_TC(T1_BASE)); }

void lpc_delay_us(uint32_t us)
{
    const uint32_t start = lpc_micros();
    while ((uint32_t)(lpc_micros() - start) < us) {
    }
}
