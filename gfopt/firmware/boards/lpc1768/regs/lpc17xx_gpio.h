/* LPC17xx fast GPIO port 0 (UM10360 chapter 9). */
#ifndef LPC17XX_GPIO_H
#define LPC17XX_GPIO_H

#define FIO0_BASE 0x2009C000u
#define FIO0DIR (FIO0_BASE + 0x00u) /* 1: output */
#define FIO0PIN (FIO0_BASE + 0x14u) /* pin levels */
#define FIO0SET (FIO0_BASE + 0x18u) /* write 1: output high */
#define FIO0CLR (FIO0_BASE + 0x1Cu) /* write 1: output low */

#define GPIO_BIT(p) (1u << (p))

#endif /* LPC17XX_GPIO_H */
