/* LPC17xx pin connect block (UM10360 chapter 8): pin functions and modes. */
#ifndef LPC17XX_PINSEL_H
#define LPC17XX_PINSEL_H

#define PINCON_BASE 0x4002C000u
#define PINSEL0 (PINCON_BASE + 0x000u)  /* P0.0 - P0.15, two bits each */
#define PINMODE0 (PINCON_BASE + 0x040u) /* P0.0 - P0.15, two bits each */
#define PINMODE_OD0 (PINCON_BASE + 0x068u) /* P0, one bit per pin */

/* Two-bit field of pin p (0..15) in PINSEL0 / PINMODE0. */
#define PIN_FIELD(p) (3u << (2u * (p)))
#define PIN_FUNC(p, f) ((uint32_t)(f) << (2u * (p)))
#define PIN_FUNC_GPIO 0u
#define PIN_FUNC_ALT1 1u /* P0.2 TXD0, P0.3 RXD0 */
#define PIN_FUNC_ALT2 2u /* P0.10 SDA2, P0.11 SCL2 */
#define PIN_FUNC_ALT3 3u /* P0.0 SDA1, P0.1 SCL1 */
#define PIN_MODE_NO_PULL 2u

#endif /* LPC17XX_PINSEL_H */
