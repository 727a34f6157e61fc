/* The emulated MPU6050's Digital Motion Processor (dmp.c), a part of the chip (mpu6050.c): its
 * memory as opaque bytes, and a behavioural model of its output (docs/emulated-mpu6050.md). */
#ifndef RIG_DMP_H
#define RIG_DMP_H

#include <stdint.h>

#define DMP_PACKET_MAX 42
#define DMP_BANK_SIZE 256
#define DMP_BANKS 32 /* BANK_SEL's MEM_SEL field, bits 4:0 */

typedef struct dmp_t {
	uint8_t mem[DMP_BANKS * DMP_BANK_SIZE];
	int loaded;          /* memory written since power-on */
	double q[4];         /* w x y z, sensor to world (the world's z is up at start) */
	double bias[3];      /* dps */
	double still_t, still_sum[3], still_ref_g[3], still_ref_a[3];
	unsigned long samples; /* since the DMP (re)started: the rate counter */
} dmp_t;

/* Power-on or DEVICE_RESET: memory cleared, no program loaded, fusion restarted. */
void dmp_power_on(dmp_t *d);
/* USER_CTRL.DMP_RESET: the fusion restarts (quaternion, bias, rate counter); memory is kept. */
void dmp_reset(dmp_t *d);
/* MEM_R_W: one byte at BANK_SEL's bank and *addr (MEM_START_ADDR), which then increments,
 * wrapping to 0 inside the same bank. */
uint8_t dmp_mem_read(dmp_t *d, uint8_t bank_sel, uint8_t *addr);
void dmp_mem_write(dmp_t *d, uint8_t bank_sel, uint8_t *addr, uint8_t v);

/* One chip sample while DMP_EN is set: the output registers' counts, their scales, the time
 * since the previous sample, and the program start address (DMP_CFG_1/2). Returns the length
 * of the FIFO packet this sample produces (0: none) and writes it to out. */
unsigned dmp_sample(dmp_t *d, const int16_t accel[3], const int16_t gyro[3],
		double accel_lsb_per_g, double gyro_lsb_per_dps, double dt, uint16_t prgm_start,
		uint8_t out[DMP_PACKET_MAX]);

#endif
