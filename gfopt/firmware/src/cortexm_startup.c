/* Cortex-M3 reset code shared by the ARM boards: copy .data, zero .bss, run
 * the board's clock setup, call main. The vector table (and Default_Handler,
 * which its weak aliases need in the same file) is the board's. */
#include <stdint.h>

extern uint32_t _sidata, _sdata, _edata, _sbss, _ebss;
extern int main(void);
void SystemInit(void);
void Reset_Handler(void);

void Reset_Handler(void)
{
    uint32_t *src = &_sidata;
    uint32_t *dst = &_sdata;
    while (dst < &_edata) {
        *dst++ = *src++;
    }
    for (dst = &_sbss; dst < &_ebss; ++dst) {
        *dst = 0;
    }
    SystemInit();
    (void)main();
    for (;;) {
    }
}
