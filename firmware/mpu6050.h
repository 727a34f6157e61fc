/* MPU6050: the firmware's driver, the one place in the firmware that knows the chip; its
 * registers are mpu6050_regs.h's. */
#ifndef MPU6050_H
#define MPU6050_H

#include <stdbool.h>
#include <stdint.h>

#include "mpu6050_regs.h"

/* CONFIG, GYRO_CONFIG and ACCEL_CONFIG values of a setting */
#define MPU6050_CONFIG_DLPF_CFG(x)      ((x) & 7)
#define MPU6050_GYRO_CONFIG_FS_SEL(x)   (((x) & 3) << MPU6050_FS_SEL_SHIFT)
#define MPU6050_ACCEL_CONFIG_AFS_SEL(x) (((x) & 3) << MPU6050_AFS_SEL_SHIFT)

#define MPU6050_RESET_MS            100     /* PS-MPU-6000A: registers valid 100 ms after reset */
#define MPU6050_DATA_LEN            14

/* Full-scale settings in the units the parameters use. */
#define MPU6050_ACCEL_FS_G(afs_sel)   (2u << (afs_sel))       /* 2, 4, 8, 16 g */
#define MPU6050_GYRO_FS_DPS(fs_sel)   (250u << (fs_sel))      /* 250 ... 2000 °/s */

enum mpu_err {
	MPU_OK,
	MPU_ERR_NACK,       /* no device answered / data not acknowledged */
	MPU_ERR_TIMEOUT,    /* the transfer never completed: bus hung */
	MPU_ERR_BUS,        /* bus error or lost arbitration */
	MPU_ERR_ID,         /* WHO_AM_I is not 0x68 */
};

struct mpu_config {
	uint16_t rate_hz;   /* 1000 / (1 + SMPLRT_DIV) with the DLPF on; 8000 / (...) off */
	uint8_t dlpf_cfg;   /* 0..6 */
	uint8_t afs_sel;    /* 0..3 */
	uint8_t fs_sel;     /* 0..3 */
};

struct mpu_sample {
	int16_t acc[3];
	int16_t temp;
	int16_t gyro[3];
};

/* Offset registers in chip order: accel X, Y, Z, then gyro X, Y, Z. */
#define MPU6050_N_OFFS 6

/* Find the chip at 0x68 or 0x69 and read WHO_AM_I into *who (0 if nobody answered).
 * MPU_ERR_ID if it answered with another value: the caller decides whether to go on. */
uint8_t mpu_probe(uint8_t *who);
uint8_t mpu_reset(void);
uint8_t mpu_configure(const struct mpu_config *cfg);
uint8_t mpu_read_offsets(int16_t off[MPU6050_N_OFFS]);
uint8_t mpu_write_offsets(const int16_t off[MPU6050_N_OFFS]);

/* Non-blocking burst read of the 14 data bytes; poll mpu_read_poll(). */
void mpu_read_start(uint8_t buf[MPU6050_DATA_LEN]);
/* The same in two halves, for a read started in an interrupt: the bus transfer (no Timer1
 * access: a 16-bit register written in an ISR under the main loop's use of another corrupts
 * the shared TEMP byte, and in simavr 1.6 such writes cost Timer1 overflows: a clock 0.8 %
 * slow, measured), and the timeout alarm
 * from the start's stamp, armed later by the main loop. */
void mpu_read_begin(uint8_t buf[MPU6050_DATA_LEN]);
void mpu_read_arm(uint16_t started);
/* MPU_OK when done, another error if the transfer failed, or -1 while still in flight. Still
 * busy when the Timer1 alarm armed by mpu_read_start() rings (1 ms: a 14-byte read takes
 * 0.4 ms at 400 kHz) is MPU_ERR_TIMEOUT, and the bus is then recovered. */
int8_t mpu_read_poll(void);
/* Sleep until the transfer in flight ends (or times out); its mpu_read_poll() result. */
int8_t mpu_wait(void);
/* The burst read's big-endian words, read into s, to its int16 fields, in place. */
void mpu_decode(struct mpu_sample *s);

/* In injection mode the firmware is the chip: add what moving the offset registers from base
 * to reg would add to the output, with the chip's scaling and rounding (docs/interfaces.md). */
void mpu_apply_offsets(struct mpu_sample *s, const int16_t reg[MPU6050_N_OFFS],
		       const int16_t base[MPU6050_N_OFFS], const struct mpu_config *cfg);

/* Counts per g / per (°/s) x 10 at the configured ranges. */
uint16_t mpu_accel_lsb_per_g(uint8_t afs_sel);
uint16_t mpu_gyro_lsb_per_dps_x10(uint8_t fs_sel);

#endif
