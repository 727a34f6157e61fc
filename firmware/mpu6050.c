#include "mpu6050.h"

#include "clock.h"
#include "twi.h"

#include <avr/interrupt.h>
#include <avr/pgmspace.h>
#include <util/delay.h>

static uint8_t mpu_addr = MPU6050_I2C_ADDRESS;

static uint8_t mpu_err_of(uint8_t st)
{
	switch (st) {
	case TWI_IDLE:
		return MPU_OK;
	case TWI_ERR_NACK:
		return MPU_ERR_NACK;
	default:
		return MPU_ERR_BUS;
	}
}

#define MPU_XFER_TIMEOUT CLOCK_CYCLES_PER_MS

int8_t mpu_read_poll(void)
{
	uint8_t st = twi_state();
	if (st != TWI_BUSY) {
		clock_alarm_off();
		return (int8_t)mpu_err_of(st);
	}
	if (!clock_alarm_rang)
		return -1;
	twi_recover();
	return MPU_ERR_TIMEOUT;
}

static void mpu_start(uint8_t reg, uint8_t *buf, uint8_t n, bool read)
{
	twi_start(mpu_addr, reg, buf, n, read);
	/* Armed after the start, so that nothing is kept across a call (no register saves): no
	 * transfer ends within the microseconds between. */
	clock_alarm_at(clock_stamp() + MPU_XFER_TIMEOUT);
}

/* Configuration-path transfer: sleeps until the TWI interrupt or the timeout alarm ends it. */
int8_t mpu_wait(void)
{
	int8_t r;
	while ((r = mpu_read_poll()) < 0) {
		cli();
		if (twi_state() == TWI_BUSY && !clock_alarm_rang)
			clock_sleep();
		sei();
	}
	return r;
}

static uint8_t mpu_xfer(uint8_t reg, uint8_t *buf, uint8_t n, bool read)
{
	mpu_start(reg, buf, n, read);
	return (uint8_t)mpu_wait();
}

static uint8_t mpu_write_reg(uint8_t reg, uint8_t val)
{
	return mpu_xfer(reg, &val, 1, false);
}

uint8_t mpu_probe(uint8_t *who)
{
	uint8_t e = MPU_ERR_NACK;
	*who = 0;
	for (uint8_t i = 0; i < 2 && e != MPU_OK; i++) {
		mpu_addr = i ? MPU6050_I2C_ADDRESS_AD0 : MPU6050_I2C_ADDRESS;
		e = mpu_xfer(MPU6050_REG_WHO_AM_I, who, 1, true);
	}
	if (e != MPU_OK)
		return e;
	/* WHO_AM_I holds AD0-independent bits 6:1 = 0x34, i.e. 0x68 on a genuine part. */
	return *who == MPU6050_WHO_AM_I_VALUE ? MPU_OK : MPU_ERR_ID;
}

uint8_t mpu_reset(void)
{
	uint8_t e = mpu_write_reg(MPU6050_REG_PWR_MGMT_1, MPU6050_BIT_DEVICE_RESET);
	if (e == MPU_OK)
		_delay_ms(MPU6050_RESET_MS);
	return e;
}

uint8_t mpu_configure(const struct mpu_config *cfg)
{
	/* Gyro output is 8 kHz with the DLPF off (0 or 7), else 1 kHz. */
	uint16_t gyro_hz = (cfg->dlpf_cfg == 0 || cfg->dlpf_cfg == 7) ? 8000 : 1000;
	/* SMPLRT_DIV, CONFIG, GYRO_CONFIG, ACCEL_CONFIG are consecutive: one burst write */
	_Static_assert(MPU6050_REG_CONFIG == MPU6050_REG_SMPLRT_DIV + 1 &&
		       MPU6050_REG_GYRO_CONFIG == MPU6050_REG_SMPLRT_DIV + 2 &&
		       MPU6050_REG_ACCEL_CONFIG == MPU6050_REG_SMPLRT_DIV + 3, "register map");
	uint8_t rates[4] = {
		(uint8_t)(gyro_hz / cfg->rate_hz - 1),
		MPU6050_CONFIG_DLPF_CFG(cfg->dlpf_cfg),
		MPU6050_GYRO_CONFIG_FS_SEL(cfg->fs_sel),
		MPU6050_ACCEL_CONFIG_AFS_SEL(cfg->afs_sel),
	};
	uint8_t e = mpu_write_reg(MPU6050_REG_PWR_MGMT_1, MPU6050_CLKSEL_PLL_XGYRO);
	if (e == MPU_OK)   /* quiet while the rate changes */
		e = mpu_write_reg(MPU6050_REG_INT_ENABLE, 0);
	if (e == MPU_OK)
		e = mpu_xfer(MPU6050_REG_SMPLRT_DIV, rates, sizeof rates, false);
	if (e == MPU_OK)
		e = mpu_write_reg(MPU6050_REG_INT_PIN_CFG, MPU6050_BIT_INT_RD_CLEAR);
	if (e == MPU_OK)
		e = mpu_write_reg(MPU6050_REG_INT_ENABLE, MPU6050_BIT_DATA_RDY_EN);
	return e;
}

/* Offsets live in two register blocks (accel at 0x06, gyro at 0x13), 3 big-endian words each. */
__attribute__((noinline))
static uint8_t mpu_offs_block(uint8_t reg, uint8_t b[6], bool read)
{
	return mpu_xfer(reg, b, 6, read);
}

uint8_t mpu_read_offsets(int16_t off[MPU6050_N_OFFS])
{
	uint8_t b[6];
	for (uint8_t blk = 0; blk < 2; blk++) {
		uint8_t e = mpu_offs_block(blk ? MPU6050_REG_XG_OFFS_USRH : MPU6050_REG_XA_OFFS_H,
						b, true);
		if (e != MPU_OK)
			return e;
		for (uint8_t i = 0; i < 3; i++)
			off[blk * 3 + i] = (int16_t)((uint16_t)b[2 * i] << 8 | b[2 * i + 1]);
	}
	return MPU_OK;
}

uint8_t mpu_write_offsets(const int16_t off[MPU6050_N_OFFS])
{
	uint8_t b[6];
	/* Accel bit 0 is reserved: keep what the chip has there. */
	uint8_t e = mpu_offs_block(MPU6050_REG_XA_OFFS_H, b, true);
	for (uint8_t blk = 0; blk < 2 && e == MPU_OK; blk++) {
		for (uint8_t i = 0; i < 3; i++) {
			uint16_t v = (uint16_t)off[blk * 3 + i];
			if (!blk)
				v = (v & 0xFFFE) | (b[2 * i + 1] & 1);
			b[2 * i] = (uint8_t)(v >> 8);
			b[2 * i + 1] = (uint8_t)v;
		}
		e = mpu_offs_block(blk ? MPU6050_REG_XG_OFFS_USRH : MPU6050_REG_XA_OFFS_H, b, false);
	}
	return e;
}

void mpu_read_start(uint8_t buf[MPU6050_DATA_LEN])
{
	mpu_start(MPU6050_REG_ACCEL_XOUT_H, buf, MPU6050_DATA_LEN, true);
}

__attribute__((always_inline)) inline   /* as twi_start() */
void mpu_read_begin(uint8_t buf[MPU6050_DATA_LEN])
{
	twi_start(mpu_addr, MPU6050_REG_ACCEL_XOUT_H, buf, MPU6050_DATA_LEN, true);
}

void mpu_read_arm(uint16_t started)
{
	clock_alarm_at(started + MPU_XFER_TIMEOUT);
}

void mpu_decode(struct mpu_sample *s)
{
	uint8_t *b = (uint8_t *)s;   /* acc[3], temp, gyro[3] are laid out as on the wire */
	for (uint8_t i = MPU6050_DATA_LEN / 2; i; i--, b += 2) {
		uint8_t hi = b[0];
		b[0] = b[1];
		b[1] = hi;
	}
}

uint16_t mpu_accel_lsb_per_g(uint8_t afs_sel)
{
	return (uint16_t)(16384u >> afs_sel);
}

__attribute__((noinline))
uint16_t mpu_gyro_lsb_per_dps_x10(uint8_t fs_sel)
{
	static const uint16_t lsb[4] PROGMEM = { 1310, 655, 328, 164 };
	return pgm_read_word(&lsb[fs_sel & 3]);
}

__attribute__((noinline))
static int16_t mpu_sat(int32_t v)
{
	return v > INT16_MAX ? INT16_MAX : v < INT16_MIN ? INT16_MIN : (int16_t)v;
}

void mpu_apply_offsets(struct mpu_sample *s, const int16_t reg[MPU6050_N_OFFS],
		       const int16_t base[MPU6050_N_OFFS], const struct mpu_config *cfg)
{
	/* One register LSB is S_a / 2048 = 8 >> AFS_SEL accel counts (bit 0 does not count) and
	 * S_g / 32.8 gyro counts (3.994 at ±250 °/s), rounded half up as the chip rounds. The
	 * chip adds before rounding; these counts are rounded already, so the gyro can differ
	 * from the chip's by one count. */
	int16_t kg = (int16_t)mpu_gyro_lsb_per_dps_x10(cfg->fs_sel);
	int16_t *w = s->acc;   /* acc[3], temp, gyro[3]: one loop over both, temp skipped */
	for (uint8_t i = 0; i < MPU6050_N_OFFS; i++) {
		bool gyro = i >= 3;
		int16_t r = reg[i], b = base[i];
		if (!gyro) {
			r &= ~1;
			b &= ~1;
		}
		int32_t d = (int32_t)r - b;
		/* floor(d kg / 328 + 1/2) with d kg + 164 shifted positive (|d kg| < 2^18 x 328),
		 * as C's division truncates */
		if (gyro)
			d = (d * kg + 164 + 328L * 262144) / 328 - 262144;
		else
			for (uint8_t k = cfg->afs_sel; k < 3; k++)   /* x 8 >> AFS_SEL */
				d += d;
		if (i == 3)
			w++;
		w[i] = mpu_sat(w[i] + d);
	}
}
