/* Cortex-M fault handlers: record the cause and the faulting PC in RAM that no
 * reset clears (.noinit), then request a system reset; the next boot reports
 * the record in its hello (gfopt_board.h). */
#include "cortexm_handlers.h"
#include "cortexm_scb.h"
/* Word 6 of the exception frame the core stacks: the return address. */
#define FRAME_PC 6

__attribute__((section(".noinit"))) static cortexm_fault_record_t fault_record;

int cortexm_take_fault_record(cortexm_fault_record_t *out)
{
    const int valid = fault_record.magic == CORTEXM_FAULT_MAGIC;
    *out = fault_record;
    fault_record.magic = 0;
    return valid;
}

void cortexm_fault(uint32_t code, const uint32_t *frame)
{
    fault_record.code = code;
    fault_record.pc = frame[FRAME_PC];
    fault_record.magic = CORTEXM_FAULT_MAGIC;
    __asm volatile("dsb" ::: "memory");
    *(volatile uint32_t *)SCB_AIRCR = AIRCR_VECTKEY | AIRCR_SYSRESETREQ;
    __asm volatile("dsb" ::: "memory");
    for (;;) {
    }
}

/* Codes as GFOPT_FAULT_* in gfopt_board.h. r0 = code, r1 = the stack the exception frame is on (MSP or PSP, LR bit 2). */
#define FAULT_HANDLER(name, code)                                                            \
    __attribute__((naked)) void name(void)                                                   \
    {                                                                                        \
        __asm volatile("movs r0, #" #code "\n"                                               \
                       "tst lr, #4\n"                                                        \
                       "ite eq\n"                                                            \
                       "mrseq r1, msp\n"                                                     \
                       "mrsne r1, psp\n"                                                     \
                       "b cortexm_fault\n");                                                 \
    }

FAULT_HANDLER(NMI_Handler, 1)
FAULT_HANDLER(HardFault_Handler, 2)
FAULT_HANDLER(MemManage_Handler, 3)
FAULT_HANDLER(BusFault_Handler, 4)
FAULT_HANDLER(UsageFault_Handler, 5)
FAULT_HANDLER(Default_Handler, 6)

#define CORTEXM_WEAK __attribute__((weak, alias("Default_Handler")))
void SVC_Handler(void) CORTEXM_WEAK;
void DebugMon_Handler(void) CORTEXM_WEAK;
void PendSV_Handler(void) CORTEXM_WEAK;
void SysTick_Handler(void) CORTEXM_WEAK;
