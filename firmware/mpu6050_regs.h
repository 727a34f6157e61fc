/* The MPU6050's registers: the one description, included by the firmware's driver
 * (firmware/mpu6050.c) and the emulated chip (rig/sim/harness/mpu6050.c); rig/model/mpu6050.py's
 * copy is checked against it (tests/unit/test_mpu6050_regs.py). Names are the register map's
 * (RM-MPU-6000A rev 4.2), prefixed as the Linux inv_mpu6050 driver does: MPU6050_REG_ for an
 * address, MPU6050_BIT_ for a bit of one; fields have a _SHIFT. The accel offset, DMP memory and
 * DMP configuration registers are undocumented: their names are i2cdevlib's. Plain #defines of
 * integer literals, so that the test can read them. */
#ifndef MPU6050_REGS_H
#define MPU6050_REGS_H

#define MPU6050_I2C_ADDRESS         0x68    /* AD0 low */
#define MPU6050_I2C_ADDRESS_AD0     0x69    /* AD0 high */
#define MPU6050_WHO_AM_I_VALUE      0x68    /* bits 6:1 = 0x34 on a genuine part, whatever AD0 */
#define MPU6050_N_REGS              0x80    /* the register pointer has 7 bits */
#define MPU6050_FIFO_SIZE           1024

#define MPU6050_REG_XA_OFFS_H       0x06    /* accel offsets, +-16 g units, bit 0 of L reserved */
#define MPU6050_REG_XA_OFFS_L       0x07
#define MPU6050_REG_YA_OFFS_H       0x08
#define MPU6050_REG_YA_OFFS_L       0x09
#define MPU6050_REG_ZA_OFFS_H       0x0A
#define MPU6050_REG_ZA_OFFS_L       0x0B
#define MPU6050_REG_XG_OFFS_USRH    0x13    /* gyro offsets, +-1000 dps units */
#define MPU6050_REG_XG_OFFS_USRL    0x14
#define MPU6050_REG_YG_OFFS_USRH    0x15
#define MPU6050_REG_YG_OFFS_USRL    0x16
#define MPU6050_REG_ZG_OFFS_USRH    0x17
#define MPU6050_REG_ZG_OFFS_USRL    0x18
#define MPU6050_REG_SMPLRT_DIV      0x19
#define MPU6050_REG_CONFIG          0x1A
#define MPU6050_REG_GYRO_CONFIG     0x1B
#define MPU6050_REG_ACCEL_CONFIG    0x1C
#define MPU6050_REG_FIFO_EN         0x23
#define MPU6050_REG_INT_PIN_CFG     0x37
#define MPU6050_REG_INT_ENABLE      0x38
#define MPU6050_REG_INT_STATUS      0x3A
#define MPU6050_REG_ACCEL_XOUT_H    0x3B    /* ACCEL XYZ, TEMP, GYRO XYZ: 14 bytes, big-endian */
#define MPU6050_REG_TEMP_OUT_H      0x41
#define MPU6050_REG_GYRO_XOUT_H     0x43
#define MPU6050_REG_GYRO_ZOUT_L     0x48
#define MPU6050_REG_USER_CTRL       0x6A
#define MPU6050_REG_PWR_MGMT_1      0x6B
#define MPU6050_REG_BANK_SEL        0x6D
#define MPU6050_REG_MEM_START_ADDR  0x6E
#define MPU6050_REG_MEM_R_W         0x6F
#define MPU6050_REG_DMP_CFG_1       0x70    /* the DMP's program start address, high byte */
#define MPU6050_REG_DMP_CFG_2       0x71    /* and low byte */
#define MPU6050_REG_FIFO_COUNTH     0x72
#define MPU6050_REG_FIFO_COUNTL     0x73
#define MPU6050_REG_FIFO_R_W        0x74
#define MPU6050_REG_WHO_AM_I        0x75

#define MPU6050_PWR_MGMT_1_RESET    0x40    /* SLEEP; the other registers reset to 0, apart from
					     * WHO_AM_I and the factory accel offsets */

/* CONFIG's DLPF_CFG is bits 2:0; GYRO_CONFIG's FS_SEL and ACCEL_CONFIG's AFS_SEL are 2 bits */
#define MPU6050_FS_SEL_SHIFT        3
#define MPU6050_AFS_SEL_SHIFT       3
/* FIFO_EN */
#define MPU6050_BIT_TEMP_FIFO_EN    0x80
#define MPU6050_BIT_XG_FIFO_EN      0x40
#define MPU6050_BIT_YG_FIFO_EN      0x20
#define MPU6050_BIT_ZG_FIFO_EN      0x10
#define MPU6050_BIT_ACCEL_FIFO_EN   0x08
/* INT_PIN_CFG */
#define MPU6050_BIT_INT_LEVEL       0x80    /* active low */
#define MPU6050_BIT_INT_OPEN        0x40    /* open drain */
#define MPU6050_BIT_LATCH_INT_EN    0x20    /* held until cleared, else a 50 us pulse */
#define MPU6050_BIT_INT_RD_CLEAR    0x10    /* any read clears INT_STATUS */
/* INT_ENABLE, and INT_STATUS's bits at the same places */
#define MPU6050_BIT_FIFO_OFLOW_EN   0x10
#define MPU6050_BIT_DMP_INT_EN      0x02
#define MPU6050_BIT_DATA_RDY_EN     0x01
#define MPU6050_BIT_FIFO_OFLOW_INT  0x10
#define MPU6050_BIT_DMP_INT         0x02
#define MPU6050_BIT_DATA_RDY_INT    0x01
/* USER_CTRL; the reset bits clear themselves */
#define MPU6050_BIT_DMP_EN          0x80
#define MPU6050_BIT_FIFO_EN         0x40
#define MPU6050_BIT_DMP_RESET       0x08
#define MPU6050_BIT_FIFO_RESET      0x04
#define MPU6050_BIT_I2C_MST_RESET   0x02
#define MPU6050_BIT_SIG_COND_RESET  0x01
/* PWR_MGMT_1 */
#define MPU6050_BIT_DEVICE_RESET    0x80
#define MPU6050_BIT_SLEEP           0x40
#define MPU6050_CLKSEL_PLL_XGYRO    0x01    /* the CLKSEL field, bits 2:0 */

#endif
