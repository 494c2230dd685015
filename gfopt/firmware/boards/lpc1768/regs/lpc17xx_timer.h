/* LPC17xx timers 0 and 1 (UM10360 chapter 21). */
#ifndef LPC17XX_TIMER_H
#define LPC17XX_TIMER_H

#define T0_BASE 0x40004000u
#define T1_BASE 0x40008000u
#define TIMER_IR(base) ((base) + 0x00u)
#define TIMER_TCR(base) ((base) + 0x04u)
#define TIMER_TC(base) ((base) + 0x08u)
#define TIMER_PR(base) ((base) + 0x0Cu)
#define TIMER_MCR(base) ((base) + 0x14u)
#define TIMER_MR0(base) ((base) + 0x18u)

/* PR for a count rate of `hz` from a peripheral clock of `pclk_hz`. */
#define TIMER_PRESCALE(pclk_hz, hz) ((uint32_t)(pclk_hz) / (uint32_t)(hz) - 1u)
#define TCR_ENABLE (1u << 0)
#define TCR_RESET (1u << 1)
#define IR_MR0 (1u << 0)
#define MCR_MR0_INTERRUPT (1u << 0)
#define MCR_MR0_RESET (1u << 1)

#endif /* LPC17XX_TIMER_H */
