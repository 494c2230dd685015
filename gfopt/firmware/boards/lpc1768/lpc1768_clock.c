/* Clock setup of the NXP LPC1768 (UM10360 chapter 4): CCLK 100 MHz from the
 * 12 MHz crystal through PLL0, every peripheral clock CCLK / 4 = 25 MHz. */
#include "regs/lpc17xx_mmio.h"
#include "regs/lpc17xx_sc.h"

void SystemInit(void);

/* 12 MHz crystal: M = 100, N = 6 gives Fcco = 2 * 100 * 12 / 6 = 400 MHz,
 * and CCLK = Fcco / 4 = 100 MHz. */
#define PLL_M 100u
#define PLL_N 6u
#define CCLK_DIV 4u
#define FLASH_CLOCKS 5u /* up to 100 MHz */

static void pll_feed(void)
{
    MMIO_WRITE(SC_PLL0FEED, PLL0FEED_FIRST);
    MMIO_WRITE(SC_PLL0FEED, PLL0FEED_SECOND);
}

void SystemInit(void)
{
    /* Run from the internal RC while the PLL is reprogrammed. */
    if (MMIO_READ(SC_PLL0STAT) & PLL0STAT_CONNECTED) {
        MMIO_WRITE(SC_PLL0CON, PLL0CON_ENABLE);
        pll_feed();
    }
    MMIO_WRITE(SC_PLL0CON, 0u);
    pll_feed();
    /* Errata PCLKSELx.1: the peripheral clock selection must be written
     * before PLL0 is enabled (written later it may not take effect). */
    MMIO_WRITE(SC_PCLKSEL0, PCLKSEL_ALL_CCLK_DIV4);
    MMIO_WRITE(SC_PCLKSEL1, PCLKSEL_ALL_CCLK_DIV4);
    /* Main oscillator on (1-20 MHz range), wait until it is stable. */
    MMIO_WRITE(SC_SCS, SCS_OSCRANGE_1_20MHZ | SCS_OSCEN);
    while (!(MMIO_READ(SC_SCS) & SCS_OSCSTAT)) {
    }
    MMIO_WRITE(SC_CLKSRCSEL, CLKSRCSEL_MAIN_OSC);
    MMIO_WRITE(SC_PLL0CFG, PLL0CFG_MSEL(PLL_M) | PLL0CFG_NSEL(PLL_N));
    pll_feed();
    MMIO_WRITE(SC_PLL0CON, PLL0CON_ENABLE);
    pll_feed();
    MMIO_WRITE(SC_CCLKCFG, CCLKCFG_DIV(CCLK_DIV));
    while (!(MMIO_READ(SC_PLL0STAT) & PLL0STAT_PLOCK)) {
    }
    MMIO_FIELD(SC_FLASHCFG, ~(uint32_t)FLASHCFG_KEEP, FLASHCFG_TIM(FLASH_CLOCKS));
    MMIO_WRITE(SC_PLL0CON, PLL0CON_ENABLE | PLL0CON_CONNECT);
    pll_feed();
    while ((MMIO_READ(SC_PLL0STAT) & (PLL0STAT_ENABLED | PLL0STAT_CONNECTED)) !=
           (PLL0STAT_ENABLED | PLL0STAT_CONNECTED)) {
    }
}
