/* The sensor half of rig's example sketches: an MPU6050 at 0x68 on Wire, set up for 100 Hz
 * (DLPF 44 Hz, +-2 g, +-250 dps, gyro X clock), calibrated while still by writing its own
 * offset registers, and a complementary filter for roll (about x) and pitch (about y), Z-Y-X
 * Euler angles in degrees with z up when flat; yaw (about z) from the gyro alone. Both examples include it (-I examples/common). */
#ifndef MPU_TILT_H
#define MPU_TILT_H

#include <Arduino.h>
#include <Wire.h>

#define MPU_ADDR 0x68
#define MPU_RATE_HZ 100
#define MPU_ACCEL_LSB_G 16384.0f /* +-2 g */
#define MPU_GYRO_LSB_DPS 131.0f  /* +-250 dps */
/* The share of the gyro's integral in each step: a time constant of about 1 s at 100 Hz. */
#define TILT_GYRO_WEIGHT 0.99f

struct MpuSample {
	int16_t ax, ay, az, gx, gy, gz;
};

struct Tilt {
	float roll_acc, pitch_acc; /* from gravity alone */
	float roll, pitch;         /* fused */
	float yaw;                 /* the gyro's alone, from 0 at the first sample: no magnetometer */
	bool started;
};

static void mpu_write(uint8_t reg, uint8_t value)
{
	Wire.beginTransmission(MPU_ADDR);
	Wire.write(reg);
	Wire.write(value);
	Wire.endTransmission();
}

static void mpu_read(uint8_t reg, uint8_t *out, uint8_t n)
{
	Wire.beginTransmission(MPU_ADDR);
	Wire.write(reg);
	Wire.endTransmission(false); /* repeated start: the chip keeps its register pointer */
	Wire.requestFrom((uint8_t)MPU_ADDR, n);
	for (uint8_t i = 0; i < n && Wire.available(); i++)
		out[i] = Wire.read();
}

static int16_t be16(const uint8_t *p) { return (int16_t)(p[0] << 8 | p[1]); }

static void mpu_write16(uint8_t reg, int16_t v)
{
	mpu_write(reg, (uint16_t)v >> 8);
	mpu_write(reg + 1, v & 0xFF);
}

static bool mpu_begin(void)
{
	Wire.begin();
	Wire.setClock(400000);
	uint8_t who = 0;
	mpu_read(0x75, &who, 1); /* WHO_AM_I */
	if (who != 0x68)
		return false;
	mpu_write(0x6B, 0x01);                   /* PWR_MGMT_1: awake, clock from gyro X */
	mpu_write(0x19, 1000 / MPU_RATE_HZ - 1); /* SMPLRT_DIV: 1 kHz / 10 */
	mpu_write(0x1A, 0x03);                   /* CONFIG: DLPF 44 Hz */
	mpu_write(0x1B, 0x00);                   /* GYRO_CONFIG: +-250 dps */
	mpu_write(0x1C, 0x00);                   /* ACCEL_CONFIG: +-2 g */
	mpu_write(0x38, 0x01);                   /* INT_ENABLE: data ready */
	return true;
}

/* Waits for the next sample (INT_STATUS's data-ready, cleared by that read) and reads it. */
static void mpu_next(MpuSample *s)
{
	uint8_t st = 0;
	do
		mpu_read(0x3A, &st, 1);
	while (!(st & 0x01));
	uint8_t b[14];
	mpu_read(0x3B, b, 14);
	s->ax = be16(b), s->ay = be16(b + 2), s->az = be16(b + 4);
	s->gx = be16(b + 8), s->gy = be16(b + 10), s->gz = be16(b + 12);
}

/* Averages n still samples and moves the chip's offset registers by the negated means, so
 * that it reads (0, 0, +1 g) and zero rate: accel offsets in +-16 g units (2048 LSB/g, bit 0
 * reserved), gyro offsets in +-1000 dps units (32.8 LSB/dps). */
static void mpu_calibrate(uint16_t n)
{
	int32_t sum[6] = { 0, 0, 0, 0, 0, 0 };
	MpuSample s;
	for (uint16_t i = 0; i < n; i++) {
		mpu_next(&s);
		sum[0] += s.ax, sum[1] += s.ay, sum[2] += s.az - (int16_t)MPU_ACCEL_LSB_G;
		sum[3] += s.gx, sum[4] += s.gy, sum[5] += s.gz;
	}
	/* Both moved from what the registers hold: the factory trim, or the offsets of an earlier
	 * boot (a reset of the Uno does not reset the chip). */
	uint8_t f[6], g[6];
	mpu_read(0x06, f, 6); /* XA_OFFS_H..ZA_OFFS_L */
	mpu_read(0x13, g, 6); /* XG_OFFS_USRH..ZG_OFFS_USRL */
	for (uint8_t i = 0; i < 3; i++) {
		float err_reg = sum[i] / (float)n * 2048.0f / MPU_ACCEL_LSB_G;
		int16_t v = be16(f + 2 * i) - (int16_t)lround(err_reg);
		mpu_write16(0x06 + 2 * i, (v & ~1) | (f[2 * i + 1] & 1));
		float gyro_reg = sum[3 + i] / (float)n * 32.8f / MPU_GYRO_LSB_DPS;
		mpu_write16(0x13 + 2 * i, be16(g + 2 * i) - (int16_t)lround(gyro_reg));
	}
}

static void tilt_update(Tilt *t, const MpuSample *s)
{
	const float deg = 57.29578f, dt = 1.0f / MPU_RATE_HZ;
	t->roll_acc = atan2f(s->ay, s->az) * deg;
	t->pitch_acc = atan2f(-s->ax, sqrtf((float)s->ay * s->ay + (float)s->az * s->az)) * deg;
	if (!t->started) {
		t->roll = t->roll_acc, t->pitch = t->pitch_acc, t->started = true;
		return;
	}
	/* Euler rates from body rates, Z-Y-X: roll' = p + tan(pitch)(q sin roll + r cos roll),
	 * pitch' = q cos roll - r sin roll */
	float p = s->gx / MPU_GYRO_LSB_DPS, q = s->gy / MPU_GYRO_LSB_DPS, r = s->gz / MPU_GYRO_LSB_DPS;
	float sr = sinf(t->roll / deg), cr = cosf(t->roll / deg);
	float roll_rate = p + tanf(t->pitch / deg) * (q * sr + r * cr);
	float pitch_rate = q * cr - r * sr;
	float yaw_rate = (q * sr + r * cr) / cosf(t->pitch / deg);
	if (fabsf(t->pitch) > 80.0f) /* roll and yaw are undefined at pitch +-90: tan() diverges */
		roll_rate = yaw_rate = 0;
	t->yaw += yaw_rate * dt;
	t->roll = TILT_GYRO_WEIGHT * (t->roll + roll_rate * dt) + (1 - TILT_GYRO_WEIGHT) * t->roll_acc;
	t->pitch = TILT_GYRO_WEIGHT * (t->pitch + pitch_rate * dt) +
		(1 - TILT_GYRO_WEIGHT) * t->pitch_acc;
}

#endif
