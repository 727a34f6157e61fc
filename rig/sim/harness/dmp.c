/* The emulated MPU6050's Digital Motion Processor. Its memory is opaque data: the model never
 * interprets a program, so any image (the tests use a synthetic one) loads and reads back. What
 * the real DMP computes is replaced by a behavioural model, configured by two plain rules
 * (docs/emulated-mpu6050.md):
 * - layout from the program start address: 0x0300 (the MotionApps 2.0 image) gives the 42-byte
 *   packet, 0x0400 (the eMPL / MotionApps 6.12 images) the 28-byte one; any other address: no
 *   packets (the model does not know what that program would send);
 * - rate: a packet every 1 + D chip samples, D the big-endian word at bank 2 address 0x16, where
 *   both libraries' configurations write their FIFO rate divider (200 Hz / (1 + D) at their
 *   SMPLRT_DIV of 4).
 * The quaternion comes from the model's own 6-axis fusion of the counts the chip measured. */
#include <math.h>
#include <string.h>
#include "dmp.h"

#define RATE_DIV_ADDR (2 * DMP_BANK_SIZE + 0x16)
enum { START_42 = 0x0300, START_28 = 0x0400 };

/* Fusion: the accelerometer pulls the estimated gravity direction towards the measured one at
 * KP rad/s per unit of error (tilt settles with a 0.5 s time constant, from identity at start);
 * a still period of STILL_S (eMPL's gyro calibration: "after eight seconds of no motion") sets
 * the gyro bias to that period's mean. Still: every sample within STILL_DPS and STILL_G of the
 * period's first. */
#define KP 2.0
#define STILL_S 8.0
#define STILL_DPS 1.0
#define STILL_G 0.05

void dmp_reset(dmp_t *d)
{
	d->q[0] = 1, d->q[1] = d->q[2] = d->q[3] = 0;
	memset(d->bias, 0, sizeof(d->bias));
	d->still_t = 0;
	d->samples = 0;
}

void dmp_power_on(dmp_t *d)
{
	memset(d->mem, 0, sizeof(d->mem));
	d->loaded = 0;
	dmp_reset(d);
}

static unsigned mem_index(uint8_t bank_sel, uint8_t addr)
{
	return (bank_sel & (DMP_BANKS - 1)) * DMP_BANK_SIZE + addr;
}

uint8_t dmp_mem_read(dmp_t *d, uint8_t bank_sel, uint8_t *addr)
{
	return d->mem[mem_index(bank_sel, (*addr)++)];
}

void dmp_mem_write(dmp_t *d, uint8_t bank_sel, uint8_t *addr, uint8_t v)
{
	d->mem[mem_index(bank_sel, (*addr)++)] = v;
	d->loaded = 1;
}

static void calibrate(dmp_t *d, const double g[3], const double a[3], double dt)
{
	int moved = d->still_t == 0;
	for (int i = 0; i < 3; i++)
		moved |= fabs(g[i] - d->still_ref_g[i]) > STILL_DPS ||
			 fabs(a[i] - d->still_ref_a[i]) > STILL_G;
	if (moved) { /* a new still period starts here */
		memcpy(d->still_ref_g, g, sizeof(d->still_ref_g));
		memcpy(d->still_ref_a, a, sizeof(d->still_ref_a));
		memset(d->still_sum, 0, sizeof(d->still_sum));
		d->still_t = 0;
	}
	for (int i = 0; i < 3; i++)
		d->still_sum[i] += g[i] * dt;
	d->still_t += dt;
	if (d->still_t >= STILL_S - 1e-9) {
		for (int i = 0; i < 3; i++)
			d->bias[i] = d->still_sum[i] / d->still_t;
		d->still_t = 0;
	}
}

static void fuse(dmp_t *d, const double g[3], const double a[3], double dt)
{
	double *q = d->q, w[3];
	for (int i = 0; i < 3; i++)
		w[i] = (g[i] - d->bias[i]) * (M_PI / 180);
	double n = sqrt(a[0] * a[0] + a[1] * a[1] + a[2] * a[2]);
	if (n > 0) { /* w += KP * (measured up x estimated up), both in sensor axes */
		double v[3] = { 2 * (q[1] * q[3] - q[0] * q[2]), 2 * (q[0] * q[1] + q[2] * q[3]),
			q[0] * q[0] - q[1] * q[1] - q[2] * q[2] + q[3] * q[3] };
		double u[3] = { a[0] / n, a[1] / n, a[2] / n };
		w[0] += KP * (u[1] * v[2] - u[2] * v[1]);
		w[1] += KP * (u[2] * v[0] - u[0] * v[2]);
		w[2] += KP * (u[0] * v[1] - u[1] * v[0]);
	}
	/* q = q * exp(w dt / 2): the exact rotation for a rate constant over the sample */
	double wn = sqrt(w[0] * w[0] + w[1] * w[1] + w[2] * w[2]), h = wn * dt / 2;
	double c = cos(h), s = wn > 0 ? sin(h) / wn : dt / 2;
	double p[4] = { c, s * w[0], s * w[1], s * w[2] };
	double r[4] = {
		q[0] * p[0] - q[1] * p[1] - q[2] * p[2] - q[3] * p[3],
		q[0] * p[1] + q[1] * p[0] + q[2] * p[3] - q[3] * p[2],
		q[0] * p[2] - q[1] * p[3] + q[2] * p[0] + q[3] * p[1],
		q[0] * p[3] + q[1] * p[2] - q[2] * p[1] + q[3] * p[0],
	};
	double rn = sqrt(r[0] * r[0] + r[1] * r[1] + r[2] * r[2] + r[3] * r[3]);
	for (int i = 0; i < 4; i++)
		q[i] = r[i] / rn;
}

static uint8_t *be32(uint8_t *p, int32_t v)
{
	uint32_t u = (uint32_t)v;
	p[0] = u >> 24, p[1] = u >> 16, p[2] = u >> 8, p[3] = u;
	return p + 4;
}

static uint8_t *be16(uint8_t *p, int16_t v)
{
	p[0] = (uint16_t)v >> 8, p[1] = (uint16_t)v;
	return p + 2;
}

unsigned dmp_sample(dmp_t *d, const int16_t accel[3], const int16_t gyro[3],
		double accel_lsb_per_g, double gyro_lsb_per_dps, double dt, uint16_t prgm_start,
		uint8_t out[DMP_PACKET_MAX])
{
	if (!d->loaded || (prgm_start != START_42 && prgm_start != START_28))
		return 0;
	double g[3], a[3];
	for (int i = 0; i < 3; i++) {
		g[i] = gyro[i] / gyro_lsb_per_dps;
		a[i] = accel[i] / accel_lsb_per_g;
	}
	calibrate(d, g, a, dt);
	fuse(d, g, a, dt);
	unsigned div = d->mem[RATE_DIV_ADDR] << 8 | d->mem[RATE_DIV_ADDR + 1];
	if (d->samples++ % (1ul + div))
		return 0;
	uint8_t *p = out;
	for (int i = 0; i < 4; i++) /* q30: 1.0 is 2^30; |q| <= 1 fits */
		p = be32(p, (int32_t)lround(d->q[i] * 1073741824.0));
	if (prgm_start == START_28) { /* accel then gyro, int16 counts */
		for (int i = 0; i < 3; i++)
			p = be16(p, accel[i]);
		for (int i = 0; i < 3; i++)
			p = be16(p, gyro[i]);
		return 28;
	}
	/* 42: gyro then accel as int32 with the counts in the high half, then 2 bytes */
	for (int i = 0; i < 3; i++)
		p = be32(p, (int32_t)((uint32_t)(uint16_t)gyro[i] << 16));
	for (int i = 0; i < 3; i++)
		p = be32(p, (int32_t)((uint32_t)(uint16_t)accel[i] << 16));
	p[0] = p[1] = 0;
	return 42;
}
