/* Cortex-M3 system control space: NVIC enables and the reset request (addresses). */
#ifndef CORTEXM_SCB_H
#define CORTEXM_SCB_H

#define NVIC_ISER0 0xE000E100u
#define SCB_AIRCR 0xE000ED0Cu
/* SHCSR: MemManage, BusFault and UsageFault enabled, so each reaches its own
 * handler (and its own code in the fault record) instead of escalating to HardFault. */
#define SCB_SHCSR 0xE000ED24u
#define SHCSR_FAULTS_ENABLE (7u << 16)
#define AIRCR_VECTKEY (0x05FAu << 16)
#define AIRCR_SYSRESETREQ (1u << 2)

#endif /* CORTEXM_SCB_H */
