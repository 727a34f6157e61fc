/* The emulated MPU6050: a TWI slave register file plus the chip's digital signal path (DLPF,
 * full scale, offsets, quantisation) exactly as docs/interfaces.md specifies, so that
 * rig/mpu6050.py, computing the same in IEEE double, gives identical counts; its FIFO and the
 * DMP's memory as docs/emulated-mpu6050.md describes. This is the one place in the harness that
 * knows the chip's registers; dmp.c models the DMP behind them. */
#include <math.h>
#include <string.h>
#include <simavr/avr_ioport.h>
#include <simavr/avr_twi.h>
#include <simavr/sim_cycle_timers.h>
#include <simavr/sim_io.h>
#include "dmp.h"
#include "harness.h"

/* Register map (RM-MPU-6000A rev 4.2, plus the undocumented offset registers). */
enum {
	XA_OFFS_H = 0x06, /* ..0x0B: accel offsets, +-16 g units, bit 0 of each L reserved */
	XG_OFFS_USRH = 0x13, /* ..0x18: gyro offsets, +-1000 dps units */
	SMPLRT_DIV = 0x19,
	CONFIG = 0x1A,
	GYRO_CONFIG = 0x1B,
	ACCEL_CONFIG = 0x1C,
	FIFO_EN = 0x23,
	INT_PIN_CFG = 0x37,
	INT_ENABLE = 0x38,
	INT_STATUS = 0x3A,
	ACCEL_XOUT_H = 0x3B, /* ..0x40 */
	TEMP_OUT_H = 0x41,
	GYRO_XOUT_H = 0x43, /* ..0x48 */
	DATA_END = 0x48,
	USER_CTRL = 0x6A,
	PWR_MGMT_1 = 0x6B,
	BANK_SEL = 0x6D,
	MEM_START_ADDR = 0x6E,
	MEM_R_W = 0x6F,
	DMP_CFG_1 = 0x70, /* the DMP's program start address, high byte, then low (0x71) */
	FIFO_COUNTH = 0x72,
	FIFO_COUNTL = 0x73,
	FIFO_R_W = 0x74,
	WHO_AM_I = 0x75,
	NREGS = 0x80,
};
enum { INT_LEVEL = 0x80, INT_OPEN = 0x40, LATCH_INT_EN = 0x20, INT_RD_CLEAR = 0x10 };
enum { DATA_RDY = 0x01, DMP_INT = 0x02, FIFO_OFLOW = 0x10 }; /* INT_ENABLE / INT_STATUS */
enum { TEMP_FIFO_EN = 0x80, XG_FIFO_EN = 0x40, YG_FIFO_EN = 0x20, ZG_FIFO_EN = 0x10,
	ACCEL_FIFO_EN = 0x08 };
/* USER_CTRL; its FIFO_EN bit is USER_FIFO_EN here (the FIFO_EN register has the name). The
 * reset bits clear themselves. */
enum { DMP_EN = 0x80, USER_FIFO_EN = 0x40, DMP_RESET = 0x08, FIFO_RESET = 0x04,
	I2C_MST_RESET = 0x02, SIG_COND_RESET = 0x01 };
enum { DEVICE_RESET = 0x80, SLEEP = 0x40 };

#define FIFO_SIZE 1024
#define INT_PULSE_CYCLES (50u * CPU_HZ / 1000000u) /* 50 us */

static const double dlpf_hz[8] = { 260, 184, 94, 44, 21, 10, 5, 260 };
static const double gyro_lsb[4] = { 131, 65.5, 32.8, 16.4 };

static struct {
	avr_t *avr;
	mpu_config_t cfg;
	avr_irq_t *irq;     /* our TWI IRQs: INPUT (to the AVR), OUTPUT (from it) */
	avr_irq_t *int_pin; /* PD2 */
	uint8_t reg[NREGS];
	uint8_t shadow[DATA_END + 1]; /* what a burst read returns: refreshed while the bus is idle */
	uint8_t ptr;        /* register pointer, kept across STOP */
	int selected;       /* addressed in the current transaction */
	int in_transfer;    /* between START to us and STOP: no shadow refresh */
	int first_write;    /* next written byte is the register pointer */
	int int_active;
	double k[8];        /* DLPF coefficient per DLPF_CFG */
	double y1[6], y2[6]; /* DLPF state, accel xyz then gyro xyz (physical units) */
	int dlpf_started;
	stim_sample_t in;   /* the current stimulus sample, held between 1 kHz ticks */
	int have_input;
	avr_cycle_count_t next_tick;
	uint8_t fifo[FIFO_SIZE]; /* a ring: fifo_n bytes from fifo_head */
	unsigned fifo_head, fifo_n;
	uint8_t fifo_last;  /* the last byte read: what FIFO_R_W returns when empty */
} m;

static int dlpf_cfg(void) { return m.reg[CONFIG] & 7; }
/* The gyro output clock: 8 kHz with the DLPF off (CFG 0 or 7), else 1 kHz. */
static unsigned tick_cycles(void) { return (dlpf_cfg() == 0 || dlpf_cfg() == 7) ? 2000 : 16000; }

static void reg_defaults(void)
{
	memset(m.reg, 0, sizeof(m.reg));
	m.reg[PWR_MGMT_1] = SLEEP;
	m.reg[WHO_AM_I] = m.cfg.who_am_i;
	for (int i = 0; i < 3; i++) {
		m.reg[XA_OFFS_H + 2 * i] = (uint16_t)m.cfg.accel_factory[i] >> 8;
		m.reg[XA_OFFS_H + 2 * i + 1] = (uint16_t)m.cfg.accel_factory[i] & 0xFF;
	}
	memset(m.shadow, 0, sizeof(m.shadow));
	m.fifo_head = m.fifo_n = 0;
	m.fifo_last = 0;
	dmp_power_on();
}

static int16_t reg16(int r) { return (int16_t)(m.reg[r] << 8 | m.reg[r + 1]); }

static void put16(int r, int16_t v)
{
	m.reg[r] = (uint16_t)v >> 8;
	m.reg[r + 1] = (uint16_t)v & 0xFF;
}

static int16_t quantise(double x)
{
	double r = floor(x + 0.5);
	return r > 32767 ? 32767 : r < -32768 ? -32768 : (int16_t)r;
}

/* --- INT pin ------------------------------------------------------------------------- */

static void drive_int(void)
{
	uint8_t c = m.reg[INT_PIN_CFG];
	int active_low = c & INT_LEVEL;
	int level;
	if (c & INT_OPEN) /* open drain can only pull low; released, the board's pull-up wins */
		level = !(m.int_active && active_low);
	else
		level = m.int_active ? !active_low : active_low;
	avr_raise_irq(m.int_pin, level);
}

static avr_cycle_count_t int_pulse_end(avr_t *avr, avr_cycle_count_t when, void *p)
{
	(void)avr; (void)when; (void)p;
	if (!(m.reg[INT_PIN_CFG] & LATCH_INT_EN)) {
		m.int_active = 0;
		drive_int();
	}
	return 0;
}

static void clear_int_status(void)
{
	m.reg[INT_STATUS] = 0;
	if (m.int_active && (m.reg[INT_PIN_CFG] & LATCH_INT_EN)) {
		m.int_active = 0;
		drive_int();
	}
}

/* --- signal path ----------------------------------------------------------------------- */

static void dlpf_step(const stim_sample_t *s)
{
	double shock = g_fault.shock_g * 9.80665; /* a shock is physical: it passes the DLPF */
	double x[6] = { s->a[0] + shock, s->a[1] + shock, s->a[2] + shock, s->w[0], s->w[1], s->w[2] };
	double k = m.k[dlpf_cfg()];
	for (int i = 0; i < 6; i++) {
		if (!m.dlpf_started) {
			m.y1[i] = m.y2[i] = x[i];
			continue;
		}
		m.y1[i] += k * (x[i] - m.y1[i]);
		m.y2[i] += k * (m.y1[i] - m.y2[i]);
	}
	m.dlpf_started = 1;
}

/* The output registers from the filtered input (frozen while the stuck fault holds). */
static void update_outputs(void)
{
	double sa = 16384 >> ((m.reg[ACCEL_CONFIG] >> 3) & 3);
	double sg = gyro_lsb[(m.reg[GYRO_CONFIG] >> 3) & 3];
	for (int i = 0; i < 3; i++) {
		double off_a = (int16_t)(reg16(XA_OFFS_H + 2 * i) & 0xFFFE) * sa / 2048.0;
		double off_g = reg16(XG_OFFS_USRH + 2 * i) * sg / 32.8;
		put16(ACCEL_XOUT_H + 2 * i, quantise(m.y2[i] / 9.80665 * sa + off_a));
		put16(GYRO_XOUT_H + 2 * i, quantise(m.y2[3 + i] * (180 / M_PI) * sg + off_g));
	}
	put16(TEMP_OUT_H, quantise((m.in.t + g_fault.temp_step - 36.53) * 340));
	if (!m.in_transfer)
		memcpy(m.shadow + ACCEL_XOUT_H, m.reg + ACCEL_XOUT_H, DATA_END + 1 - ACCEL_XOUT_H);
}

/* --- FIFO ---------------------------------------------------------------------------------- */

/* Appends n bytes; a full FIFO drops its oldest byte for each new one (the register map: "the
 * oldest data will be lost"). Returns FIFO_OFLOW if it dropped any, else 0. */
static uint8_t fifo_push(const uint8_t *p, unsigned n)
{
	uint8_t oflow = 0;
	for (unsigned i = 0; i < n; i++) {
		if (m.fifo_n == FIFO_SIZE) {
			m.fifo_head = (m.fifo_head + 1) % FIFO_SIZE;
			m.fifo_n--;
			oflow = FIFO_OFLOW;
		}
		m.fifo[(m.fifo_head + m.fifo_n++) % FIFO_SIZE] = p[i];
	}
	return oflow;
}

/* Reading an empty FIFO returns the last byte read before (the register map's FIFO_R_W). */
static uint8_t fifo_pop(void)
{
	if (m.fifo_n) {
		m.fifo_last = m.fifo[m.fifo_head];
		m.fifo_head = (m.fifo_head + 1) % FIFO_SIZE;
		m.fifo_n--;
	}
	return m.fifo_last;
}

/* A latched sample into the FIFO: the sensor registers FIFO_EN selects, in register order
 * (accel, temp, gyro x, y, z; the slaves' data is not modelled). */
static uint8_t fifo_sample(void)
{
	static const struct { uint8_t bit, reg, len; } src[] = { { ACCEL_FIFO_EN, ACCEL_XOUT_H, 6 },
		{ TEMP_FIFO_EN, TEMP_OUT_H, 2 }, { XG_FIFO_EN, GYRO_XOUT_H, 2 },
		{ YG_FIFO_EN, GYRO_XOUT_H + 2, 2 }, { ZG_FIFO_EN, GYRO_XOUT_H + 4, 2 } };
	uint8_t oflow = 0;
	for (unsigned i = 0; i < sizeof(src) / sizeof(src[0]); i++)
		if (m.reg[FIFO_EN] & src[i].bit)
			oflow |= fifo_push(m.reg + src[i].reg, src[i].len);
	return oflow;
}

/* The DMP's step for this sample (while DMP_EN): its packet goes into the FIFO if enabled, and
 * each packet raises DMP_INT. */
static uint8_t dmp_step(void)
{
	if (!(m.reg[USER_CTRL] & DMP_EN))
		return 0;
	int16_t a[3], g[3];
	for (int i = 0; i < 3; i++) {
		a[i] = reg16(ACCEL_XOUT_H + 2 * i);
		g[i] = reg16(GYRO_XOUT_H + 2 * i);
	}
	uint8_t pkt[DMP_PACKET_MAX];
	unsigned n = dmp_sample(a, g, 16384 >> ((m.reg[ACCEL_CONFIG] >> 3) & 3),
			gyro_lsb[(m.reg[GYRO_CONFIG] >> 3) & 3],
			(1.0 + m.reg[SMPLRT_DIV]) * tick_cycles() / CPU_HZ,
			(uint16_t)(m.reg[DMP_CFG_1] << 8 | m.reg[DMP_CFG_1 + 1]), pkt);
	if (!n)
		return 0;
	uint8_t oflow = (m.reg[USER_CTRL] & USER_FIFO_EN) ? fifo_push(pkt, n) : 0;
	return DMP_INT | oflow;
}

/* A new sample: the output registers, then what goes into the FIFO; INT_STATUS gets every
 * cause, and INT is asserted once if INT_ENABLE enables any of them. */
static void latch_sample(avr_cycle_count_t at)
{
	if (!g_fault.stuck)
		update_outputs();
	uint8_t cause = DATA_RDY;
	if (m.reg[USER_CTRL] & USER_FIFO_EN)
		cause |= fifo_sample();
	cause |= dmp_step();
	m.reg[INT_STATUS] |= cause;
	if ((m.reg[INT_ENABLE] & cause) && !g_fault.int_stop) {
		/* the chip's clock, not instruction granular; and the AVR's sleep so far (duty) */
		event("int %llu %llu", (unsigned long long)at, (unsigned long long)g_sleep_cycles);
		probes_int(at);
		m.int_active = 1;
		drive_int();
		if (!(m.reg[INT_PIN_CFG] & LATCH_INT_EN)) {
			avr_cycle_timer_cancel(m.avr, int_pulse_end, NULL);
			avr_cycle_timer_register(m.avr, INT_PULSE_CYCLES, int_pulse_end, NULL);
		}
	}
}

/* One gyro clock tick at cycle `at`: a new stimulus sample every 16000 cycles (blocking for
 * the host: this is the lockstep), the DLPF at 1 kHz, a latched sample every 1+SMPLRT_DIV. */
static void tick(avr_cycle_count_t at)
{
	if (at % CYCLES_PER_SAMPLE == 0 && !stim_ended()) {
		if (stim_next_sample(&m.in, at)) {
			m.have_input = 1;
			dlpf_step(&m.in);
		} else {
			m.have_input = 0; /* `E`: the chip has no more input, no more samples */
			harness_begin_drain(at);
		}
	}
	uint64_t n = at / tick_cycles();
	if (m.have_input && !(m.reg[PWR_MGMT_1] & SLEEP) && n % (1u + m.reg[SMPLRT_DIV]) == 0)
		latch_sample(at);
}

static avr_cycle_count_t tick_timer(avr_t *avr, avr_cycle_count_t when, void *p)
{
	(void)avr; (void)when; (void)p;
	tick(m.next_tick);
	uart_log_tx(m.next_tick);
	if (g_realtime)
		pace_realtime();
	else if (wall_tick())
		stim_poll(0);
	m.next_tick += tick_cycles() - m.next_tick % tick_cycles();
	return m.next_tick;
}

void mpu_start(void)
{
	m.next_tick = 0;
	tick(0);
	m.next_tick = tick_cycles();
	avr_cycle_timer_register(m.avr, m.next_tick - m.avr->cycle, tick_timer, NULL);
}

void mpu_avr_reset(void)
{
	m.selected = m.in_transfer = 0; /* the AVR's reset aborted any transfer: the bus is idle */
	avr_cycle_timer_register(m.avr, m.next_tick > m.avr->cycle ? m.next_tick - m.avr->cycle : 1,
			tick_timer, NULL);
	if (m.int_active && !(m.reg[INT_PIN_CFG] & LATCH_INT_EN))
		avr_cycle_timer_register(m.avr, 1, int_pulse_end, NULL);
	drive_int();
}

/* --- TWI slave --------------------------------------------------------------------------- */

static void write_reg(uint8_t r, uint8_t v)
{
	switch (r) {
	case INT_STATUS:
	case ACCEL_XOUT_H ... DATA_END:
	case FIFO_COUNTH:
	case FIFO_COUNTL:
	case WHO_AM_I:
		return; /* read only */
	case FIFO_R_W:
		m.reg[INT_STATUS] |= fifo_push(&v, 1);
		return;
	case MEM_R_W:
		dmp_mem_write(m.reg[BANK_SEL], &m.reg[MEM_START_ADDR], v);
		return;
	case USER_CTRL:
		if (v & FIFO_RESET)
			m.fifo_head = m.fifo_n = 0;
		if (v & DMP_RESET)
			dmp_reset();
		v &= ~(DMP_RESET | FIFO_RESET | I2C_MST_RESET | SIG_COND_RESET);
		break;
	case PWR_MGMT_1:
		if (v & DEVICE_RESET) {
			reg_defaults();
			m.int_active = 0;
			drive_int();
			return;
		}
		break;
	}
	m.reg[r & (NREGS - 1)] = v;
	if (r == INT_PIN_CFG)
		drive_int();
}

static uint8_t read_reg(uint8_t r)
{
	r &= NREGS - 1;
	uint8_t v;
	switch (r) {
	case ACCEL_XOUT_H ... DATA_END:
		v = m.shadow[r];
		break;
	case FIFO_COUNTH: /* reading the high byte latches both (the low byte alone does not) */
		m.reg[FIFO_COUNTH] = m.fifo_n >> 8;
		m.reg[FIFO_COUNTL] = m.fifo_n & 0xFF;
		v = m.reg[r];
		break;
	case FIFO_R_W:
		v = fifo_pop();
		break;
	case MEM_R_W:
		v = dmp_mem_read(m.reg[BANK_SEL], &m.reg[MEM_START_ADDR]);
		break;
	default:
		v = m.reg[r];
	}
	if (r == INT_STATUS || (m.reg[INT_PIN_CFG] & INT_RD_CLEAR))
		clear_int_status();
	return v;
}

/* The register pointer auto-increments, except at the two data ports: a burst there streams
 * the FIFO or DMP memory (whose own address, MEM_START_ADDR, increments instead). */
static uint8_t next_ptr(uint8_t r)
{
	return (r == FIFO_R_W || r == MEM_R_W) ? r : (r + 1) & (NREGS - 1);
}

static void twi_hook(avr_irq_t *irq, uint32_t value, void *param)
{
	(void)irq; (void)param;
	avr_twi_msg_irq_t v = { .u.v = value };
	uint8_t cond = v.u.twi.msg;
	if (cond & TWI_COND_STOP) {
		if (m.selected && m.in_transfer)
			memcpy(m.shadow + ACCEL_XOUT_H, m.reg + ACCEL_XOUT_H, DATA_END + 1 - ACCEL_XOUT_H);
		m.selected = m.in_transfer = 0;
	}
	if (cond & TWI_COND_START) {
		m.selected = (v.u.twi.addr >> 1) == m.cfg.addr && !g_fault.nack;
		if (m.selected) {
			m.in_transfer = 1; /* a repeated start keeps the snapshot */
			m.first_write = !(v.u.twi.addr & 1);
			avr_raise_irq(m.irq + TWI_IRQ_INPUT, avr_twi_irq_msg(TWI_COND_ACK, v.u.twi.addr, 1));
		}
	}
	if (!m.selected)
		return;
	if (cond & TWI_COND_WRITE) {
		avr_raise_irq(m.irq + TWI_IRQ_INPUT, avr_twi_irq_msg(TWI_COND_ACK, v.u.twi.addr, 1));
		if (m.first_write) {
			m.ptr = v.u.twi.data & (NREGS - 1);
			m.first_write = 0;
		} else {
			write_reg(m.ptr, v.u.twi.data);
			m.ptr = next_ptr(m.ptr);
		}
	}
	if (cond & TWI_COND_READ) {
		uint8_t b = read_reg(m.ptr);
		m.ptr = next_ptr(m.ptr);
		avr_raise_irq(m.irq + TWI_IRQ_INPUT, avr_twi_irq_msg(TWI_COND_READ, v.u.twi.addr, b));
	}
}

void mpu_set_who_am_i(uint8_t v)
{
	m.cfg.who_am_i = v; /* a DEVICE_RESET keeps it */
	m.reg[WHO_AM_I] = v;
}

static const char *irq_names[2] = { [TWI_IRQ_INPUT] = "8>mpu6050.out",
	[TWI_IRQ_OUTPUT] = "32<mpu6050.in" };

void mpu_init(avr_t *avr, const mpu_config_t *cfg)
{
	m.avr = avr;
	m.cfg = *cfg;
	for (int c = 0; c < 8; c++)
		m.k[c] = 1 - exp(-2 * M_PI * 1.554 * dlpf_hz[c] / 1000);
	reg_defaults();
	m.irq = avr_alloc_irq(&avr->irq_pool, 0, 2, irq_names);
	avr_irq_register_notify(m.irq + TWI_IRQ_OUTPUT, twi_hook, NULL);
	avr_connect_irq(m.irq + TWI_IRQ_INPUT, avr_io_getirq(avr, AVR_IOCTL_TWI_GETIRQ(0), TWI_IRQ_INPUT));
	avr_connect_irq(avr_io_getirq(avr, AVR_IOCTL_TWI_GETIRQ(0), TWI_IRQ_OUTPUT), m.irq + TWI_IRQ_OUTPUT);
	m.int_pin = avr_io_getirq(avr, AVR_IOCTL_IOPORT_GETIRQ('D'), 2);
}
