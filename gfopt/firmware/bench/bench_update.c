/* Instructions per estimator update, counted under QEMU -icount shift=0.
 *
 * Runs on qemu-system-arm -M mps2-an385 with semihosting. Under -icount every
 * guest instruction advances virtual time by the same amount, and SysTick
 * (processor clock) counts virtual time, so SysTick ticks are proportional to
 * instructions. The ratio is calibrated in the same run: a loop of
 * 100 x 1000 NOPs against the same loop with no NOPs is exactly 100000
 * instructions. Each update loop is measured against the same loop calling
 * an empty function with the same arguments; the difference over K updates is
 * the estimator's cost. The result goes out through semihosting SYS_WRITE0. */
#include <stdint.h>

#include "gfopt_estimator.h"
#include "gfopt_layout_config.h"

#define SYST_CSR (*(volatile uint32_t *)0xE000E010u)
#define SYST_RVR (*(volatile uint32_t *)0xE000E014u)
#define SYST_CVR (*(volatile uint32_t *)0xE000E018u)
#define UPDATES 1000u
#define ROWS 16u

static int16_t counts[ROWS][GFOPT_MAX_SENSORS];
static float readings[ROWS][GFOPT_MAX_SENSORS];

static int semihost(int op, const void *arg)
{
    register int r0 __asm__("r0") = op;
    register const void *r1 __asm__("r1") = arg;
    __asm__ volatile("bkpt 0xab" : "+r"(r0) : "r"(r1) : "memory");
    return r0;
}

static uint32_t now(void) { return SYST_CVR; }
static uint32_t elapsed(uint32_t start, uint32_t end) { return (start - end) & 0xFFFFFFu; }

__attribute__((noinline)) static void empty_counts(gfopt_estimator_t *est, const int16_t *c,
                                                   gfopt_output_t *out)
{
    __asm__ volatile("" : : "r"(est), "r"(c), "r"(out) : "memory");
}

__attribute__((noinline)) static void empty_float(gfopt_estimator_t *est, const float *a,
                                                  gfopt_output_t *out)
{
    __asm__ volatile("" : : "r"(est), "r"(a), "r"(out) : "memory");
}

#define NOP10 "nop\n nop\n nop\n nop\n nop\n nop\n nop\n nop\n nop\n nop\n"
#define NOP100 NOP10 NOP10 NOP10 NOP10 NOP10 NOP10 NOP10 NOP10 NOP10 NOP10

__attribute__((noinline)) static void nops_1000(void)
{
    __asm__ volatile(NOP100 NOP100 NOP100 NOP100 NOP100 NOP100 NOP100 NOP100 NOP100 NOP100);
}

__attribute__((noinline)) static void nops_0(void) { __asm__ volatile(""); }

static char *put_uint(char *p, const char *label, uint32_t v)
{
    char digits[12];
    int n = 0;
    while (*label) *p++ = *label++;
    do {
        digits[n++] = (char)('0' + v % 10u);
        v /= 10u;
    } while (v);
    while (n) *p++ = digits[--n];
    *p++ = ' ';
    return p;
}

int main(void)
{
    static char line[256];
    gfopt_estimator_t est;
    gfopt_output_t out;
    uint32_t seed = 12345u, k, t0, t_counts, t_empty_c, t_float, t_empty_f, t_nop, t_nop0;
    uint32_t block[2] = {0x20026u, 0u}; /* ADP_Stopped_ApplicationExit, status 0 */
    unsigned i, r;
    char *p = line;
    for (r = 0; r < ROWS; ++r) {
        for (i = 0; i < GFOPT_MAX_SENSORS; ++i) {
            seed = seed * 1664525u + 1013904223u;
            counts[r][i] = (int16_t)((int32_t)(seed >> 19) - 4096); /* -4096..4095 */
            readings[r][i] = (float)counts[r][i] * gfopt_layout_config.count_to_mps2;
        }
    }
    SYST_RVR = 0xFFFFFFu;
    SYST_CVR = 0u;
    SYST_CSR = 5u; /* enable, processor clock, no interrupt */
    gfopt_estimator_init(&est, &gfopt_layout_config, 0);

    t0 = now();
    for (k = 0; k < UPDATES; ++k) gfopt_estimator_update_counts(&est, counts[k % ROWS], &out);
    t_counts = elapsed(t0, now());
    t0 = now();
    for (k = 0; k < UPDATES; ++k) empty_counts(&est, counts[k % ROWS], &out);
    t_empty_c = elapsed(t0, now());
    t0 = now();
    for (k = 0; k < UPDATES; ++k) gfopt_estimator_update(&est, readings[k % ROWS], &out);
    t_float = elapsed(t0, now());
    t0 = now();
    for (k = 0; k < UPDATES; ++k) empty_float(&est, readings[k % ROWS], &out);
    t_empty_f = elapsed(t0, now());
    t0 = now();
    for (k = 0; k < 100u; ++k) nops_1000();
    t_nop = elapsed(t0, now());
    t0 = now();
    for (k = 0; k < 100u; ++k) nops_0();
    t_nop0 = elapsed(t0, now());

    p = put_uint(p, "updates=", UPDATES);
    p = put_uint(p, "n=", gfopt_layout_config.n_sensors);
    p = put_uint(p, "counts=", t_counts);
    p = put_uint(p, "counts_empty=", t_empty_c);
    p = put_uint(p, "float=", t_float);
    p = put_uint(p, "float_empty=", t_empty_f);
    p = put_uint(p, "nop100k=", t_nop);
    p = put_uint(p, "nop0=", t_nop0);
    p = put_uint(p, "coupled=", (uint32_t)est.angular_coupled * 2u + est.linear_coupled);
    *p++ = '\n';
    *p = 0;
    semihost(0x04, line);          /* SYS_WRITE0 */
    semihost(0x20, block);         /* SYS_EXIT_EXTENDED */
    for (;;) {
    }
}
