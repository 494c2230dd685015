/* UART divisor search for the LPC17xx (see lpc1768_baud.h). */
#include "lpc1768_baud.h"

uint32_t lpc_uart_divisors(uint32_t pclk, uint32_t baud, uint32_t *dl, uint32_t *div_add,
                           uint32_t *mul)
{
    uint32_t best_err = 0xFFFFFFFFu, m, d;
    *dl = 1u;
    *div_add = 0u;
    *mul = 1u;
    for (m = 1u; m <= 15u; ++m) {
        for (d = 0u; d < m; ++d) {
            uint64_t denom = 16ull * baud * (m + d);
            uint64_t latch = ((uint64_t)pclk * m + denom / 2u) / denom;
            uint64_t actual;
            uint32_t err;
            if (latch < (d ? 3u : 1u) || latch > 0xFFFFu) {
                continue;
            }
            actual = ((uint64_t)pclk * m + 8ull * latch * (m + d)) / (16ull * latch * (m + d));
            err = (uint32_t)(actual > baud ? actual - baud : baud - actual);
            if (err < best_err) {
                best_err = err;
                *dl = (uint32_t)latch;
                *div_add = d;
                *mul = m;
            }
        }
    }
    return best_err;
}
