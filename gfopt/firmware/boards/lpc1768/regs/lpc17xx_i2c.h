/* LPC17xx I2C interfaces (UM10360 chapter 19): registers, control bits and the
 * master-mode status codes. */
#ifndef LPC17XX_I2C_H
#define LPC17XX_I2C_H

#define I2C1_BASE 0x4005C000u
#define I2C2_BASE 0x400A0000u
#define I2C_CONSET(base) ((base) + 0x00u)
#define I2C_STAT(base) ((base) + 0x04u)
#define I2C_DAT(base) ((base) + 0x08u)
#define I2C_SCLH(base) ((base) + 0x10u)
#define I2C_SCLL(base) ((base) + 0x14u)
#define I2C_CONCLR(base) ((base) + 0x18u)

/* CONSET / CONCLR bits */
#define I2C_AA (1u << 2)
#define I2C_SI (1u << 3)
#define I2C_STO (1u << 4) /* CONSET only */
#define I2C_STA (1u << 5)
#define I2C_EN (1u << 6)
#define I2C_STAT_MASK 0xF8u

/* Master status codes */
#define I2C_ST_BUS_ERROR 0x00u
#define I2C_ST_START 0x08u
#define I2C_ST_REP_START 0x10u
#define I2C_ST_SLA_W_ACK 0x18u
#define I2C_ST_SLA_W_NACK 0x20u
#define I2C_ST_DATA_W_ACK 0x28u
#define I2C_ST_DATA_W_NACK 0x30u
#define I2C_ST_ARB_LOST 0x38u
#define I2C_ST_SLA_R_ACK 0x40u
#define I2C_ST_SLA_R_NACK 0x48u
#define I2C_ST_DATA_R_ACK 0x50u
#define I2C_ST_DATA_R_NACK 0x58u
#define I2C_ST_IDLE 0xF8u

#endif /* LPC17XX_I2C_H */
