/* Vector table of the QEMU mps2-an385 board (Cortex-M3). */
#include "cortexm_handlers.h"

/* QEMU needs no clock setup. */
void SystemInit(void) {}

/* UART0 receive (IRQ 0), where the board uses it (weak: 0 in images that do not). */
extern void UART0RX_IRQHandler(void) __attribute__((weak));

__attribute__((section(".isr_vector"), used)) void (*const vector_table[17])(void) = {
    (void (*)(void))(&_estack),
    Reset_Handler,
    NMI_Handler,
    HardFault_Handler,
    MemManage_Handler,
    BusFault_Handler,
    UsageFault_Handler,
    0, 0, 0, 0,
    SVC_Handler,
    DebugMon_Handler,
    0,
    PendSV_Handler,
    SysTick_Handler,
    UART0RX_IRQHandler, /* IRQ 0 */
};
