/* LPC17xx watchdog timer (UM10360 chapter 28). */
#ifndef LPC17XX_WDT_H
#define LPC17XX_WDT_H

#define WDT_BASE 0x40000000u
#define WDT_MOD (WDT_BASE + 0x00u)
#define WDT_TC (WDT_BASE + 0x04u)
#define WDT_FEED (WDT_BASE + 0x08u)
#define WDT_CLKSEL (WDT_BASE + 0x10u)

#define WDMOD_WDEN (1u << 0)
#define WDMOD_WDRESET (1u << 1)
#define WDMOD_WDTOF (1u << 2)
#define WDCLKSEL_IRC 0u
#define WDT_FEED_FIRST 0xAAu
#define WDT_FEED_SECOND 0x55u
/* The watchdog counts the 4 MHz IRC divided by 4: 1 count per microsecond. */
#define WDT_COUNTS_PER_US 1u

#endif /* LPC17XX_WDT_H */
