/* LPC17xx system control block (UM10360 chapters 3-4): clocks, power, reset. */
#ifndef LPC17XX_SC_H
#define LPC17XX_SC_H

#define SC_BASE 0x400FC000u
#define SC_FLASHCFG (SC_BASE + 0x000u)
#define SC_PLL0CON (SC_BASE + 0x080u)
#define SC_PLL0CFG (SC_BASE + 0x084u)
#define SC_PLL0STAT (SC_BASE + 0x088u)
#define SC_PLL0FEED (SC_BASE + 0x08Cu)
#define SC_PCONP (SC_BASE + 0x0C4u)
#define SC_CCLKCFG (SC_BASE + 0x104u)
#define SC_CLKSRCSEL (SC_BASE + 0x10Cu)
#define SC_RSID (SC_BASE + 0x180u)
#define SC_SCS (SC_BASE + 0x1A0u)
#define SC_PCLKSEL0 (SC_BASE + 0x1A8u)
#define SC_PCLKSEL1 (SC_BASE + 0x1ACu)

/* FLASHCFG: FLASHTIM in bits 15:12 (clocks - 1); bits 11:0 must keep their reset value. */
#define FLASHCFG_KEEP 0x0FFFu
#define FLASHCFG_TIM(clocks) (((uint32_t)(clocks) - 1u) << 12)

/* PLL0CON / PLL0STAT */
#define PLL0CON_ENABLE (1u << 0)
#define PLL0CON_CONNECT (1u << 1)
#define PLL0CFG_MSEL(m) ((uint32_t)(m) - 1u)
#define PLL0CFG_NSEL(n) (((uint32_t)(n) - 1u) << 16)
#define PLL0STAT_ENABLED (1u << 24)
#define PLL0STAT_CONNECTED (1u << 25)
#define PLL0STAT_PLOCK (1u << 26)
#define PLL0FEED_FIRST 0xAAu
#define PLL0FEED_SECOND 0x55u

/* CCLKCFG: CCLKSEL = divider - 1; CLKSRCSEL */
#define CCLKCFG_DIV(d) ((uint32_t)(d) - 1u)
#define CLKSRCSEL_MAIN_OSC 1u

/* SCS: main oscillator */
#define SCS_OSCRANGE_1_20MHZ 0u
#define SCS_OSCEN (1u << 5)
#define SCS_OSCSTAT (1u << 6)

/* PCLKSELx: two bits per peripheral; 0 = CCLK / 4 for every peripheral. */
#define PCLKSEL_ALL_CCLK_DIV4 0u

/* PCONP: peripheral power bits */
#define PCONP_TIM0 (1u << 1)
#define PCONP_TIM1 (1u << 2)
#define PCONP_UART0 (1u << 3)
#define PCONP_I2C1 (1u << 19)
#define PCONP_I2C2 (1u << 26)

/* RSID: reset source (write 1 to clear) */
#define RSID_POR (1u << 0)
#define RSID_EXTR (1u << 1)
#define RSID_WDTR (1u << 2)
#define RSID_BODR (1u << 3)
#define RSID_ALL (RSID_POR | RSID_EXTR | RSID_WDTR | RSID_BODR)

#endif /* LPC17XX_SC_H */
