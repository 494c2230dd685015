/* The Cortex-M system handlers every board's vector table uses, and the fault
 * record they leave for the next boot (definitions: cortexm_faults.c). */
#ifndef CORTEXM_HANDLERS_H
#define CORTEXM_HANDLERS_H

#include <stdint.h>

extern uint32_t _estack;
void Reset_Handler(void);
void SystemInit(void);

/* An unexpected interrupt: recorded (GFOPT_FAULT_UNEXPECTED_IRQ), then reset. */
void Default_Handler(void);
/* Faults: each records its cause and the stacked PC, then resets the core. */
void NMI_Handler(void);
void HardFault_Handler(void);
void MemManage_Handler(void);
void BusFault_Handler(void);
void UsageFault_Handler(void);
/* Handlers the firmware does not use (weak: Default_Handler unless a board defines them). */
void SVC_Handler(void);
void DebugMon_Handler(void);
void PendSV_Handler(void);
void SysTick_Handler(void);

/* The record a fault handler leaves in RAM that no reset clears. */
typedef struct {
    uint32_t magic; /* CORTEXM_FAULT_MAGIC when the rest is valid */
    uint32_t code;  /* GFOPT_FAULT_* (gfopt_board.h) */
    uint32_t pc;    /* the stacked program counter */
} cortexm_fault_record_t;

#define CORTEXM_FAULT_MAGIC 0xFA017EC0u

/* Take the record left before this boot (and clear it): 1 if there was one. */
int cortexm_take_fault_record(cortexm_fault_record_t *out);
/* Record `code` with the exception frame `frame` and reset the core. */
void cortexm_fault(uint32_t code, const uint32_t *frame);

#endif /* CORTEXM_HANDLERS_H */
