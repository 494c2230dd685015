/* Vector table and clock setup of the NXP LPC1768 (Cortex-M3).
 *
 * Entry 7 (offset 0x1C) is left zero here; the build patches it to the two's
 * complement of the sum of entries 0-6, which the boot ROM checks before it
 * starts user code. */
#include "cortexm_handlers.h"

void TIMER0_IRQHandler(void) CORTEXM_WEAK;
void UART0_IRQHandler(void) CORTEXM_WEAK;

#define SYSTEM_VECTORS 16
#define IRQ_VECTORS 35

__attribute__((section(".isr_vector"), used))
void (*const vector_table[SYSTEM_VECTORS + IRQ_VECTORS])(void) = {
    (void (*)(void))(&_estack),
    Reset_Handler,
    NMI_Handler,
    HardFault_Handler,
    MemManage_Handler,
    BusFault_Handler,
    UsageFault_Handler,
    0, /* 7: vector checksum, patched by the build */
    0, 0, 0,
    SVC_Handler,
    DebugMon_Handler,
    0,
    PendSV_Handler,
    SysTick_Handler,
    /* IRQ 0 WDT, 1 TIMER0, 2 TIMER1, 3 TIMER2, 4 TIMER3, 5 UART0 */
    Default_Handler, TIMER0_IRQHandler, Default_Handler, Default_Handler, Default_Handler,
    UART0_IRQHandler,
    /* IRQ 6..34 */
    Default_Handler, Default_Handler, Default_Handler, Default_Handler, Default_Handler,
    Default_Handler, Default_Handler, Default_Handler, Default_Handler, Default_Handler,
    Default_Handler, Default_Handler, Default_Handler, Default_Handler, Default_Handler,
    Default_Handler, Default_Handler, Default_Handler, Default_Handler, Default_Handler,
    Default_Handler, Default_Handler, Default_Handler, Default_Handler, Default_Handler,
    Default_Handler, Default_Handler, Default_Handler, Default_Handler,
};

/* No code read protection (any other value at 0x2FC may lock the part). */
__attribute__((section(".crp"), used)) const uint32_t crp_word = 0xFFFFFFFFu;

/* System control block registers. */
#define SC_BASE 0x400FC000u
#define REG(off) (*(volatile uint32_t *)(SC_BASE + (off)))
#define FLASHCFG REG(0x000u)
#define PLL0CON REG(0x080u)
#define PLL0CFG REG(0x084u)
#define PLL0STAT REG(0x088u)
#define PLL0FEED REG(0x08Cu)
#define CCLKCFG REG(0x104u)
#define CLKSRCSEL REG(0x10Cu)
#define SCS REG(0x1A0u)
#define PCLKSEL0 REG(0x1A8u)
#define PCLKSEL1 REG(0x1ACu)

#define PLL0STAT_ENABLED (1u << 24)
#define PLL0STAT_CONNECTED (1u << 25)
#define PLL0STAT_PLOCK (1u << 26)

/* 12 MHz crystal: M = 100, N = 6 gives Fcco = 2 * 100 * 12 / 6 = 400 MHz,
 * and CCLK = Fcco / 4 = 100 MHz. All peripheral clocks CCLK / 4 = 25 MHz. */
#define PLL_M 100u
#define PLL_N 6u
#define CCLK_DIV 4u

static void pll_feed(void)
{
    PLL0FEED = 0xAAu;
    PLL0FEED = 0x55u;
}

void SystemInit(void)
{
    /* Run from the internal RC while the PLL is reprogrammed. */
    if (PLL0STAT & PLL0STAT_CONNECTED) {
        PLL0CON = 1u;
        pll_feed();
    }
    PLL0CON = 0u;
    pll_feed();
    /* Main oscillator on (1-20 MHz range), wait until it is stable. */
    SCS = (1u << 5);
    while (!(SCS & (1u << 6))) {
    }
    CLKSRCSEL = 1u;
    PLL0CFG = (PLL_M - 1u) | ((PLL_N - 1u) << 16);
    pll_feed();
    PLL0CON = 1u;
    pll_feed();
    CCLKCFG = CCLK_DIV - 1u;
    while (!(PLL0STAT & PLL0STAT_PLOCK)) {
    }
    /* Flash accelerator: 5 CPU clocks per access, up to 100 MHz. */
    FLASHCFG = (FLASHCFG & 0x0FFFu) | (4u << 12);
    PLL0CON = 3u;
    pll_feed();
    while ((PLL0STAT & (PLL0STAT_ENABLED | PLL0STAT_CONNECTED)) !=
           (PLL0STAT_ENABLED | PLL0STAT_CONNECTED)) {
    }
    PCLKSEL0 = 0u;
    PCLKSEL1 = 0u;
}
