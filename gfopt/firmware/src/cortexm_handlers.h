/* Default_Handler and the weak Cortex-M system handlers, for a board's
 * vector-table file (weak aliases must sit in the file that defines their
 * target, so each startup file includes this exactly once). */
#ifndef CORTEXM_HANDLERS_H
#define CORTEXM_HANDLERS_H

#include <stdint.h>

extern uint32_t _estack;
void Reset_Handler(void);
void SystemInit(void);
void Default_Handler(void);

/* An unexpected fault or interrupt: stop here, where a debugger finds it. */
void Default_Handler(void)
{
    for (;;) {
    }
}

#define CORTEXM_WEAK __attribute__((weak, alias("Default_Handler")))
void NMI_Handler(void) CORTEXM_WEAK;
void HardFault_Handler(void) CORTEXM_WEAK;
void MemManage_Handler(void) CORTEXM_WEAK;
void BusFault_Handler(void) CORTEXM_WEAK;
void UsageFault_Handler(void) CORTEXM_WEAK;
void SVC_Handler(void) CORTEXM_WEAK;
void DebugMon_Handler(void) CORTEXM_WEAK;
void PendSV_Handler(void) CORTEXM_WEAK;
void SysTick_Handler(void) CORTEXM_WEAK;

#endif /* CORTEXM_HANDLERS_H */
