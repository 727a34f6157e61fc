/* The emulated MPU6050: a TWI slave register file plus the chip's digital signal path (DLPF,
 * full scale, offsets, quantisation) exactly as docs/interfaces.md specifies, so that
 * rig/model/mpu6050.py, computing the same in IEEE double, gives identical counts; its FIFO and
 * the DMP's memory as docs/emulated-mpu6050.md describes. This is the one place in the harness
 * that knows the chip's registers (firmware/mpu6050_regs.h); dmp.c models the DMP behind them.
 * A simavr part (mpu6050.h): no state outside its instance. */
#include <math.h>
#include <string.h>
#include <simavr/avr_twi.h>
#include <simavr/sim_cycle_timers.h>
#include <simavr/sim_io.h>
#include "mpu6050.h"

#define INT_PULSE_US 50

static const double dlpf_hz[8] = { 260, 184, 94, 44, 21, 10, 5, 260 };
static const double gyro_lsb[4] = { 131, 65.5, 32.8, 16.4 };

/* A register's address by its name in mpu6050_regs.h. */
#define R(name) MPU6050_REG_##name
/* The data registers, ACCEL_XOUT_H .. GYRO_ZOUT_L: 14 bytes. */
#define DATA_LEN (R(GYRO_ZOUT_L) + 1 - R(ACCEL_XOUT_H))

static int dlpf_cfg(const mpu6050_t *p) { return p->reg[R(CONFIG)] & 7; }

/* The gyro output clock: 8 kHz with the DLPF off (CFG 0 or 7), else 1 kHz. */
static unsigned tick_cycles(const mpu6050_t *p)
{
	return (dlpf_cfg(p) == 0 || dlpf_cfg(p) == 7) ? p->cycles_per_ms / 8 : p->cycles_per_ms;
}

static unsigned accel_lsb_per_g(const mpu6050_t *p)
{
	return 16384 >> ((p->reg[R(ACCEL_CONFIG)] >> MPU6050_AFS_SEL_SHIFT) & 3);
}

static double gyro_lsb_per_dps(const mpu6050_t *p)
{
	return gyro_lsb[(p->reg[R(GYRO_CONFIG)] >> MPU6050_FS_SEL_SHIFT) & 3];
}

static void reg_defaults(mpu6050_t *p)
{
	memset(p->reg, 0, sizeof(p->reg));
	p->reg[R(PWR_MGMT_1)] = MPU6050_PWR_MGMT_1_RESET;
	p->reg[R(WHO_AM_I)] = p->cfg.who_am_i;
	for (int i = 0; i < 3; i++) {
		p->reg[R(XA_OFFS_H) + 2 * i] = (uint16_t)p->cfg.accel_factory[i] >> 8;
		p->reg[R(XA_OFFS_H) + 2 * i + 1] = (uint16_t)p->cfg.accel_factory[i] & 0xFF;
	}
	memset(p->shadow, 0, sizeof(p->shadow));
	p->fifo_head = p->fifo_n = 0;
	p->fifo_last = 0;
	dmp_power_on(&p->dmp);
}

static int16_t reg16(const mpu6050_t *p, int r) { return (int16_t)(p->reg[r] << 8 | p->reg[r + 1]); }

static void put16(mpu6050_t *p, int r, int16_t v)
{
	p->reg[r] = (uint16_t)v >> 8;
	p->reg[r + 1] = (uint16_t)v & 0xFF;
}

static void refresh_shadow(mpu6050_t *p)
{
	memcpy(p->shadow + R(ACCEL_XOUT_H), p->reg + R(ACCEL_XOUT_H), DATA_LEN);
}

static int16_t quantise(double x)
{
	double r = floor(x + 0.5);
	return r > 32767 ? 32767 : r < -32768 ? -32768 : (int16_t)r;
}

/* --- INT pin ------------------------------------------------------------------------- */

static void drive_int(mpu6050_t *p)
{
	uint8_t c = p->reg[R(INT_PIN_CFG)];
	int active_low = c & MPU6050_BIT_INT_LEVEL;
	int level;
	if (c & MPU6050_BIT_INT_OPEN) /* open drain only pulls low; released, the pull-up wins */
		level = !(p->int_active && active_low);
	else
		level = p->int_active ? !active_low : active_low;
	avr_raise_irq(p->int_pin, level);
}

static avr_cycle_count_t int_pulse_end(avr_t *avr, avr_cycle_count_t when, void *param)
{
	(void)avr; (void)when;
	mpu6050_t *p = param;
	if (!(p->reg[R(INT_PIN_CFG)] & MPU6050_BIT_LATCH_INT_EN)) {
		p->int_active = 0;
		drive_int(p);
	}
	return 0;
}

static void clear_int_status(mpu6050_t *p)
{
	p->reg[R(INT_STATUS)] = 0;
	if (p->int_active && (p->reg[R(INT_PIN_CFG)] & MPU6050_BIT_LATCH_INT_EN)) {
		p->int_active = 0;
		drive_int(p);
	}
}

/* --- signal path ----------------------------------------------------------------------- */

static void dlpf_step(mpu6050_t *p, const mpu6050_input_t *s)
{
	double x[6] = { s->a[0], s->a[1], s->a[2], s->w[0], s->w[1], s->w[2] };
	double k = p->k[dlpf_cfg(p)];
	for (int i = 0; i < 6; i++) {
		if (!p->dlpf_started) {
			p->y1[i] = p->y2[i] = x[i];
			continue;
		}
		p->y1[i] += k * (x[i] - p->y1[i]);
		p->y2[i] += k * (p->y1[i] - p->y2[i]);
	}
	p->dlpf_started = 1;
}

/* The output registers from the filtered input. */
static void update_outputs(mpu6050_t *p)
{
	double sa = accel_lsb_per_g(p);
	double sg = gyro_lsb_per_dps(p);
	for (int i = 0; i < 3; i++) {
		double off_a = (int16_t)(reg16(p, R(XA_OFFS_H) + 2 * i) & 0xFFFE) * sa / 2048.0;
		double off_g = reg16(p, R(XG_OFFS_USRH) + 2 * i) * sg / 32.8;
		put16(p, R(ACCEL_XOUT_H) + 2 * i, quantise(p->y2[i] / 9.80665 * sa + off_a));
		put16(p, R(GYRO_XOUT_H) + 2 * i, quantise(p->y2[3 + i] * (180 / M_PI) * sg + off_g));
	}
	put16(p, R(TEMP_OUT_H), quantise((p->in.t - 36.53) * 340));
	if (!p->in_transfer)
		refresh_shadow(p);
}

/* --- FIFO ---------------------------------------------------------------------------------- */

/* Appends n bytes; a full FIFO drops its oldest byte for each new one (the register map: "the
 * oldest data will be lost"). Returns FIFO_OFLOW_INT if it dropped any, else 0. */
static uint8_t fifo_push(mpu6050_t *p, const uint8_t *b, unsigned n)
{
	uint8_t oflow = 0;
	for (unsigned i = 0; i < n; i++) {
		if (p->fifo_n == MPU6050_FIFO_SIZE) {
			p->fifo_head = (p->fifo_head + 1) % MPU6050_FIFO_SIZE;
			p->fifo_n--;
			oflow = MPU6050_BIT_FIFO_OFLOW_INT;
		}
		p->fifo[(p->fifo_head + p->fifo_n++) % MPU6050_FIFO_SIZE] = b[i];
	}
	return oflow;
}

/* Reading an empty FIFO returns the last byte read before (the register map's FIFO_R_W). */
static uint8_t fifo_pop(mpu6050_t *p)
{
	if (p->fifo_n) {
		p->fifo_last = p->fifo[p->fifo_head];
		p->fifo_head = (p->fifo_head + 1) % MPU6050_FIFO_SIZE;
		p->fifo_n--;
	}
	return p->fifo_last;
}

/* A latched sample into the FIFO: the sensor registers FIFO_EN selects, in register order
 * (accel, temp, gyro x, y, z; the slaves' data is not modelled). */
static uint8_t fifo_sample(mpu6050_t *p)
{
	static const struct { uint8_t bit, reg, len; } src[] = {
		{ MPU6050_BIT_ACCEL_FIFO_EN, R(ACCEL_XOUT_H), 6 },
		{ MPU6050_BIT_TEMP_FIFO_EN, R(TEMP_OUT_H), 2 },
		{ MPU6050_BIT_XG_FIFO_EN, R(GYRO_XOUT_H), 2 },
		{ MPU6050_BIT_YG_FIFO_EN, R(GYRO_XOUT_H) + 2, 2 },
		{ MPU6050_BIT_ZG_FIFO_EN, R(GYRO_XOUT_H) + 4, 2 } };
	uint8_t oflow = 0;
	for (unsigned i = 0; i < sizeof(src) / sizeof(src[0]); i++)
		if (p->reg[R(FIFO_EN)] & src[i].bit)
			oflow |= fifo_push(p, p->reg + src[i].reg, src[i].len);
	return oflow;
}

/* The DMP's step for this sample (while DMP_EN): its packet goes into the FIFO if enabled, and
 * each packet raises DMP_INT. */
static uint8_t dmp_step(mpu6050_t *p)
{
	if (!(p->reg[R(USER_CTRL)] & MPU6050_BIT_DMP_EN))
		return 0;
	int16_t a[3], g[3];
	for (int i = 0; i < 3; i++) {
		a[i] = reg16(p, R(ACCEL_XOUT_H) + 2 * i);
		g[i] = reg16(p, R(GYRO_XOUT_H) + 2 * i);
	}
	uint8_t pkt[DMP_PACKET_MAX];
	unsigned n = dmp_sample(&p->dmp, a, g, accel_lsb_per_g(p), gyro_lsb_per_dps(p),
			(1.0 + p->reg[R(SMPLRT_DIV)]) * tick_cycles(p) / p->avr->frequency,
			(uint16_t)(p->reg[R(DMP_CFG_1)] << 8 | p->reg[R(DMP_CFG_2)]), pkt);
	if (!n)
		return 0;
	uint8_t oflow = (p->reg[R(USER_CTRL)] & MPU6050_BIT_FIFO_EN) ? fifo_push(p, pkt, n) : 0;
	return MPU6050_BIT_DMP_INT | oflow;
}

/* A new sample: the output registers (frozen while stuck), then what goes into the FIFO;
 * INT_STATUS gets every cause, and INT is asserted once if INT_ENABLE enables any of them. */
static void latch_sample(mpu6050_t *p, avr_cycle_count_t at)
{
	p->world.sampled(p->world.param, at);
	if (!p->stuck)
		update_outputs(p);
	uint8_t cause = MPU6050_BIT_DATA_RDY_INT;
	if (p->reg[R(USER_CTRL)] & MPU6050_BIT_FIFO_EN)
		cause |= fifo_sample(p);
	cause |= dmp_step(p);
	p->reg[R(INT_STATUS)] |= cause;
	if ((p->reg[R(INT_ENABLE)] & cause) && !p->int_stop) {
		p->world.int_asserted(p->world.param, at);
		p->int_active = 1;
		drive_int(p);
		if (!(p->reg[R(INT_PIN_CFG)] & MPU6050_BIT_LATCH_INT_EN)) {
			avr_cycle_timer_cancel(p->avr, int_pulse_end, p);
			avr_cycle_timer_register(p->avr, INT_PULSE_US * (p->cycles_per_ms / 1000),
					int_pulse_end, p);
		}
	}
}

/* One clock tick at cycle `at`: the world's input at each 1 ms instant (the DLPF runs at
 * 1 kHz), a latched sample every 1 + SMPLRT_DIV ticks. */
static void tick(mpu6050_t *p, avr_cycle_count_t at)
{
	if (at % p->cycles_per_ms == 0 && !p->input_ended) {
		if (p->world.input(p->world.param, at, &p->in)) {
			p->have_input = 1;
			dlpf_step(p, &p->in);
		} else {
			p->have_input = 0; /* no more input: no more samples */
			p->input_ended = 1;
		}
	}
	uint64_t n = at / tick_cycles(p);
	if (p->have_input && !(p->reg[R(PWR_MGMT_1)] & MPU6050_BIT_SLEEP) &&
			n % (1u + p->reg[R(SMPLRT_DIV)]) == 0)
		latch_sample(p, at);
}

static avr_cycle_count_t tick_timer(avr_t *avr, avr_cycle_count_t when, void *param)
{
	(void)avr; (void)when;
	mpu6050_t *p = param;
	tick(p, p->next_tick);
	p->world.ticked(p->world.param, p->next_tick);
	p->next_tick += tick_cycles(p) - p->next_tick % tick_cycles(p);
	return p->next_tick;
}

void mpu6050_start(mpu6050_t *p)
{
	p->next_tick = 0;
	tick(p, 0);
	p->next_tick = tick_cycles(p);
	avr_cycle_timer_register(p->avr, p->next_tick - p->avr->cycle, tick_timer, p);
}

void mpu6050_avr_reset(mpu6050_t *p)
{
	p->selected = p->in_transfer = 0; /* the AVR's reset aborted any transfer: the bus is idle */
	avr_cycle_timer_register(p->avr,
			p->next_tick > p->avr->cycle ? p->next_tick - p->avr->cycle : 1, tick_timer, p);
	if (p->int_active && !(p->reg[R(INT_PIN_CFG)] & MPU6050_BIT_LATCH_INT_EN))
		avr_cycle_timer_register(p->avr, 1, int_pulse_end, p);
	drive_int(p);
}

/* --- TWI slave --------------------------------------------------------------------------- */

static void write_reg(mpu6050_t *p, uint8_t r, uint8_t v)
{
	p->world.register_written(p->world.param, p->avr->cycle, r, v);
	switch (r) {
	case R(INT_STATUS):
	case R(ACCEL_XOUT_H) ... R(GYRO_ZOUT_L):
	case R(FIFO_COUNTH):
	case R(FIFO_COUNTL):
	case R(WHO_AM_I):
		return; /* read only */
	case R(FIFO_R_W):
		p->reg[R(INT_STATUS)] |= fifo_push(p, &v, 1);
		return;
	case R(MEM_R_W):
		dmp_mem_write(&p->dmp, p->reg[R(BANK_SEL)], &p->reg[R(MEM_START_ADDR)], v);
		return;
	case R(USER_CTRL):
		if (v & MPU6050_BIT_FIFO_RESET)
			p->fifo_head = p->fifo_n = 0;
		if (v & MPU6050_BIT_DMP_RESET)
			dmp_reset(&p->dmp);
		v &= ~(MPU6050_BIT_DMP_RESET | MPU6050_BIT_FIFO_RESET | MPU6050_BIT_I2C_MST_RESET |
		       MPU6050_BIT_SIG_COND_RESET);
		break;
	case R(PWR_MGMT_1):
		if (v & MPU6050_BIT_DEVICE_RESET) {
			reg_defaults(p);
			p->int_active = 0;
			drive_int(p);
			return;
		}
		break;
	}
	p->reg[r & (MPU6050_N_REGS - 1)] = v;
	if (r == R(INT_PIN_CFG))
		drive_int(p);
}

static uint8_t read_reg(mpu6050_t *p, uint8_t r)
{
	r &= MPU6050_N_REGS - 1;
	uint8_t v;
	switch (r) {
	case R(ACCEL_XOUT_H) ... R(GYRO_ZOUT_L):
		v = p->shadow[r];
		break;
	case R(FIFO_COUNTH): /* reading the high byte latches both (the low byte alone does not) */
		p->reg[R(FIFO_COUNTH)] = p->fifo_n >> 8;
		p->reg[R(FIFO_COUNTL)] = p->fifo_n & 0xFF;
		v = p->reg[r];
		break;
	case R(FIFO_R_W):
		v = fifo_pop(p);
		break;
	case R(MEM_R_W):
		v = dmp_mem_read(&p->dmp, p->reg[R(BANK_SEL)], &p->reg[R(MEM_START_ADDR)]);
		break;
	default:
		v = p->reg[r];
	}
	if (r == R(INT_STATUS) || (p->reg[R(INT_PIN_CFG)] & MPU6050_BIT_INT_RD_CLEAR))
		clear_int_status(p);
	return v;
}

/* The register pointer auto-increments, except at the two data ports: a burst there streams
 * the FIFO or DMP memory (whose own address, MEM_START_ADDR, increments instead). */
static uint8_t next_ptr(uint8_t r)
{
	return (r == R(FIFO_R_W) || r == R(MEM_R_W)) ? r : (r + 1) & (MPU6050_N_REGS - 1);
}

static void twi_hook(avr_irq_t *irq, uint32_t value, void *param)
{
	(void)irq;
	mpu6050_t *p = param;
	avr_twi_msg_irq_t v = { .u.v = value };
	uint8_t cond = v.u.twi.msg;
	avr_irq_t *to_avr = p->irq + MPU6050_TWI_IRQ_INPUT;
	if (cond & TWI_COND_STOP) {
		if (p->selected && p->in_transfer)
			refresh_shadow(p);
		p->selected = p->in_transfer = 0;
	}
	if (cond & TWI_COND_START) {
		p->selected = (v.u.twi.addr >> 1) == p->cfg.addr && !p->nack;
		if (p->selected) {
			p->in_transfer = 1; /* a repeated start keeps the snapshot */
			p->first_write = !(v.u.twi.addr & 1);
			avr_raise_irq(to_avr, avr_twi_irq_msg(TWI_COND_ACK, v.u.twi.addr, 1));
		}
	}
	if (!p->selected)
		return;
	if (cond & TWI_COND_WRITE) {
		avr_raise_irq(to_avr, avr_twi_irq_msg(TWI_COND_ACK, v.u.twi.addr, 1));
		if (p->first_write) {
			p->ptr = v.u.twi.data & (MPU6050_N_REGS - 1);
			p->first_write = 0;
		} else {
			write_reg(p, p->ptr, v.u.twi.data);
			p->ptr = next_ptr(p->ptr);
		}
	}
	if (cond & TWI_COND_READ) {
		uint8_t b = read_reg(p, p->ptr);
		p->ptr = next_ptr(p->ptr);
		avr_raise_irq(to_avr, avr_twi_irq_msg(TWI_COND_READ, v.u.twi.addr, b));
	}
}

void mpu6050_set_who_am_i(mpu6050_t *p, uint8_t v)
{
	p->cfg.who_am_i = v; /* a DEVICE_RESET keeps it */
	p->reg[R(WHO_AM_I)] = v;
}

static const char *irq_names[MPU6050_IRQ_COUNT] = {
	[MPU6050_TWI_IRQ_INPUT] = "8>mpu6050.out", [MPU6050_TWI_IRQ_OUTPUT] = "32<mpu6050.in" };

void mpu6050_init(avr_t *avr, mpu6050_t *p, const mpu6050_config_t *cfg,
		const mpu6050_world_t *world)
{
	memset(p, 0, sizeof(*p));
	p->avr = avr;
	p->cfg = *cfg;
	p->world = *world;
	p->cycles_per_ms = avr->frequency / 1000;
	for (int c = 0; c < 8; c++)
		p->k[c] = 1 - exp(-2 * M_PI * 1.554 * dlpf_hz[c] / 1000);
	reg_defaults(p);
	p->irq = avr_alloc_irq(&avr->irq_pool, 0, MPU6050_IRQ_COUNT, irq_names);
	avr_irq_register_notify(p->irq + MPU6050_TWI_IRQ_OUTPUT, twi_hook, p);
}

void mpu6050_attach(avr_t *avr, mpu6050_t *p, uint32_t twi_irq_base, avr_irq_t *int_pin)
{
	avr_connect_irq(p->irq + MPU6050_TWI_IRQ_INPUT,
			avr_io_getirq(avr, twi_irq_base, TWI_IRQ_INPUT));
	avr_connect_irq(avr_io_getirq(avr, twi_irq_base, TWI_IRQ_OUTPUT),
			p->irq + MPU6050_TWI_IRQ_OUTPUT);
	p->int_pin = int_pin;
}
