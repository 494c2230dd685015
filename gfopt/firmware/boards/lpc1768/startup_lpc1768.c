/* Vector table of the NXP LPC1768 (Cortex-M3); the clock setup is in
 * lpc1768_clock.c.
 *
 * Entry 7 (offset 0x1C) is left zero here; the build patches it to the two's
 * complement of the sum of entries 0-6, which the boot ROM checks before it
 * starts user code. */
#include "cortexm_handlers.h"

/* The board's interrupt handlers (board_lpc1768.c). */
void TIMER0_IRQHandler(void);
void UART0_IRQHandler(void);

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
