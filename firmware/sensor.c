#include "sensor.h"

#include "board.h"
#include "clock.h"
#include "config.h"
#include "flash.h"
#include "mav.h"
#include "twi.h"

#include <avr/interrupt.h>
#include <avr/io.h>
#include <avr/pgmspace.h>
#include <string.h>

#define SENSOR_RETRY_TICKS    61    /* Timer1 ticks (4.1 ms): 250 ms between bring-up attempts */
#define SENSOR_ERRS_DOWN      3     /* failed reads in a row before re-initialising */
#define SENSOR_GOOD_UP        100   /* good samples in a row that end a fault */
#define SENSOR_TEMP_STEP      680   /* TEMP_OUT counts (340 per °C): 2 °C between two samples */

static uint8_t sensor_who;
static bool sensor_have_base, sensor_have_cal, sensor_on;
static int16_t sensor_base[MPU6050_N_OFFS];   /* offset registers at power-on (factory) */
static struct mpu_config sensor_cfg;          /* as last written to the chip */
static struct mpu_sample *sensor_dst;       /* the caller's sample, read into in place */
/* READ_DONE: a configuration transfer needed the bus, so the sample read was waited for and
 * its result kept (sensor_read_r, sensor_read_t) for sensor_poll(). */
enum { SENSOR_IDLE, SENSOR_READING, SENSOR_READ_DONE, SENSOR_DOWN };
static volatile uint8_t sensor_st;   /* IDLE -> READING also in the data-ready interrupt */
static int8_t sensor_read_r;
static uint16_t sensor_read_t;
static uint16_t sensor_cur_stamp;
static bool sensor_cur_ovr;
static uint8_t sensor_errs;
static uint8_t sensor_good;
static uint8_t sensor_last_tick;           /* last good read, bring-up or listen */
static uint8_t sensor_drdy_seen;           /* sensor_drdy_n when last looked at */
static uint32_t sensor_drdy_due;           /* clock_cycles() then + sensor_drdy_limit */
static uint32_t sensor_drdy_limit;         /* cycles without data-ready that make a fault */
static uint8_t sensor_cur_n;               /* sensor_drdy_n at the sample being read */
static uint8_t sensor_prev_n;              /* sensor_drdy_n at the sample checked before */
static uint16_t sensor_same;               /* data-readies since the data last changed */
static int16_t sensor_temp;                /* TEMP_OUT of the last plausible sample */
static bool sensor_temp_ok;                /* ... if there is one since the last (re)start */
static uint8_t sensor_reported;   /* fault last announced by STATUSTEXT */
static uint8_t sensor_flt;

/* Shared with the data-ready interrupt. */
static volatile bool sensor_pending, sensor_inproc;
static volatile uint16_t sensor_stamp;
static volatile uint8_t sensor_drdy_n;
static volatile bool sensor_ovr_new;      /* for the sample whose data-ready is pending */
/* The data-ready interrupt may start the read itself (idle, listening, nobody else on the
 * bus, sensor_dst free): then no turn of a busy loop delays the bus, and at 1 kHz the read
 * (~0.4 ms) is most of the sample's time. Cleared by whoever takes the bus. */
static volatile bool sensor_isr_may_read;
static volatile bool sensor_read_unarmed;   /* ... and then its timeout is the loop's to arm */
static volatile uint32_t sensor_ovr_total;

ISR(INT0_vect)
{
	uint16_t t = clock_stamp();   /* 22 cycles in: push 3, in, eor, push 7 */
	CLOCK_WAKE_FROM(t, 22);
	uint8_t n = sensor_drdy_n + 1;
	sensor_drdy_n = n;
	if (sensor_inproc) {
		sensor_ovr_total++;
		sensor_ovr_new = true;
	} else {
		sensor_inproc = true;
		board_dbg_high();
		if (sensor_isr_may_read) {
			sensor_isr_may_read = false;
			sensor_cur_stamp = t;
			sensor_cur_ovr = false;
			sensor_cur_n = n;
			sensor_st = SENSOR_READING;
			sensor_read_unarmed = true;
			mpu_read_begin((uint8_t *)sensor_dst);
			clock_events |= CLOCK_EV_DRDY;
			return;
		}
	}
	sensor_stamp = t;
	sensor_pending = true;
	clock_events |= CLOCK_EV_DRDY;
}

void sensor_sample_begin(void)
{
	sensor_inproc = true;
	board_dbg_high();
}

void sensor_sample_end(void)
{
	cli();
	/* Each sample gets its own pulse on the debug pin, so the n-th rising edge marks the n-th
	 * sample from outside. A data-ready that came meanwhile keeps the next one in process. */
	board_dbg_low();
	if (sensor_pending)
		board_dbg_high();
	else
		sensor_inproc = false;
	sei();
}

uint32_t sensor_overruns(void)
{
	cli();
	uint32_t n = sensor_ovr_total;
	sei();
	return n;
}

uint8_t sensor_who_am_i(void)
{
	return sensor_who;
}

uint8_t sensor_fault(void)
{
	return sensor_flt;
}

static void sensor_mark_alive(void)
{
	sensor_last_tick = clock_tick;
	sensor_drdy_due = clock_cycles() + sensor_drdy_limit;
	sensor_drdy_seen = sensor_drdy_n;
}

/* The chip's registers from the configuration, and the data-ready timeout for its rate. */
static uint8_t sensor_chip_config(void)
{
	config_chip(&sensor_cfg);
	/* Data-ready is missing when two in a row did not come: two periods and a half after the
	 * last one was served (2.5 ms at 1 kHz, 25 ms at 100 Hz). */
	sensor_drdy_limit = config_period() * 5 / 2;
	return mpu_configure(&sensor_cfg);
}

/* Called with no transfer in flight, so the Timer1 alarm is free: it is pointed at the
 * deadline for the loop to wake then (further than a Timer1 wrap away, it rings early and
 * is pointed again). */
__attribute__((noinline))   /* sensor_poll(), run every loop turn, needs no register saves */
static bool sensor_drdy_late(void)
{
	if (sensor_drdy_n != sensor_drdy_seen)
		sensor_mark_alive();
	clock_alarm_at((uint16_t)sensor_drdy_due);
	/* Read after arming: a deadline that passed meanwhile is seen now, not a wrap later. */
	return (int32_t)(sensor_drdy_due - clock_cycles()) <= 0;
}

static const char sensor_fn_absent[] PROGMEM = "no answer";
static const char sensor_fn_timeout[] PROGMEM = "I2C timeout, bus recovered";
static const char sensor_fn_nack[] PROGMEM = "I2C NACK";
static const char sensor_fn_bus[] PROGMEM = "I2C bus error";
static const char sensor_fn_drdy[] PROGMEM = "no data-ready";
static const char sensor_fn_stuck[] PROGMEM = "stuck data";
static const char sensor_fn_temp[] PROGMEM = "temperature step";
/* By fault, from SENSOR_FAULT_ABSENT. */
static const char *const sensor_fault_names[] PROGMEM = {
	sensor_fn_absent, sensor_fn_timeout, sensor_fn_nack, sensor_fn_bus, sensor_fn_drdy,
	sensor_fn_stuck, sensor_fn_temp,
};

/* Faults are announced from sensor_report(), outside the sample path: a STATUSTEXT there
 * would cost the sample its time and the stack its depth. */
__attribute__((noinline))
static void sensor_raise(uint8_t f)
{
	sensor_good = 0;
	sensor_flt = f;
}

void sensor_report(void)
{
	uint8_t f = sensor_flt;
	if (f == sensor_reported)
		return;
	sensor_reported = f;
	if (f == SENSOR_FAULT_NONE)
		mav_statustext_P(MAV_SEVERITY_INFO, PSTR("MPU6050 recovered"));
	else
		mav_statustext_P(MAV_SEVERITY_CRITICAL, PSTR("MPU6050 fault: %S"),
				 (const char *)pgm_read_word(&sensor_fault_names[f - 1]));
}

__attribute__((noinline))
static uint8_t sensor_fault_of(uint8_t e)
{
	switch (e) {
	case MPU_ERR_TIMEOUT:
		return SENSOR_FAULT_TIMEOUT;
	case MPU_ERR_NACK:
		return SENSOR_FAULT_NACK;
	default:
		return SENSOR_FAULT_BUS;
	}
}

/* A read the data-ready interrupt started gets its timeout (an alarm pending from before, the
 * data-ready deadline, is replaced and forgotten). */
static void sensor_read_arm(void)
{
	if (sensor_read_unarmed) {
		sensor_read_unarmed = false;
		mpu_read_arm(sensor_cur_stamp);
	}
}

/* Before a configuration transfer: let a sample read in flight end, keeping its result. */
static void sensor_bus_take(void)
{
	sensor_isr_may_read = false;   /* then a read in flight is the last one until we are done */
	if (sensor_st != SENSOR_READING)
		return;
	sensor_read_arm();
	sensor_read_r = mpu_wait();
	sensor_read_t = twi_done_stamp();
	sensor_st = SENSOR_READ_DONE;
}

__attribute__((noinline))
FLASH_LEAN static uint8_t sensor_offsets_out(void)
{
	sensor_bus_take();
	return mpu_write_offsets(CONFIG_OFFS);
}

/* Everything the chip must hold; run at boot and after a fault. */
static bool sensor_bringup(void)
{
	sensor_temp_ok = false;   /* the die may have changed while the chip was down */
	uint8_t e = mpu_probe(&sensor_who);
	if (e == MPU_ERR_ID) {
		/* Clones answer with other values and mostly work: say so and go on. */
		mav_statustext_P(MAV_SEVERITY_WARNING, PSTR("MPU6050 WHO_AM_I 0x%x, expected 0x%x"),
				 sensor_who, MPU6050_WHO_AM_I_VALUE);
		e = MPU_OK;
	}
	if (e == MPU_OK && !sensor_have_base) {
		e = mpu_reset();
		if (e == MPU_OK)
			e = mpu_read_offsets(sensor_base);
		if (e == MPU_OK) {
			sensor_have_base = true;
			if (!sensor_have_cal)
				memcpy(CONFIG_OFFS, sensor_base, CONFIG_OFFS_SIZE);
		}
	}
	if (e == MPU_OK) {
		e = sensor_chip_config();
	}
	if (e == MPU_OK)
		e = sensor_offsets_out();
	sensor_mark_alive();
	if (e != MPU_OK) {
		sensor_raise(e == MPU_ERR_NACK ? SENSOR_FAULT_ABSENT : sensor_fault_of(e));
		sensor_st = SENSOR_DOWN;
		return false;
	}
	sensor_errs = 0;
	sensor_st = SENSOR_IDLE;
	return true;
}

__attribute__((noinline))
void sensor_init(bool have_cal)
{
	/* PD2 plain input: with the pull-up on, simavr 1.6 re-raises the pin on any PORTD write. */
	DDRD &= ~_BV(BOARD_INT_BIT);
	PORTD &= ~_BV(BOARD_INT_BIT);
	EICRA = _BV(ISC01) | _BV(ISC00);   /* INT0 on the rising edge of the 50 us pulse */
	sensor_have_cal = have_cal;
	twi_init();
	sensor_bringup();
}

__attribute__((noinline))
void sensor_configure(void)
{
	if (sensor_st == SENSOR_DOWN)
		return;   /* the next bring-up writes it */
	sensor_bus_take();
	uint8_t e = sensor_chip_config();
	sensor_mark_alive();
	if (e != MPU_OK) {
		sensor_raise(sensor_fault_of(e));
		sensor_st = SENSOR_DOWN;
	}
}

void sensor_write_offsets(void)
{
	if (sensor_st != SENSOR_DOWN && sensor_offsets_out() != MPU_OK)
		sensor_st = SENSOR_DOWN;
}

void sensor_factory_offsets(void)
{
	memcpy(CONFIG_OFFS, sensor_base, CONFIG_OFFS_SIZE);
	sensor_write_offsets();
}

void sensor_listen(bool on)
{
	/* A read in flight belongs to the old mode: finish it on the bus, drop the sample. */
	sensor_bus_take();
	if (sensor_st == SENSOR_READ_DONE) {
		sensor_st = SENSOR_IDLE;
		sensor_sample_end();
	}
	cli();
	sensor_on = on;
	sensor_pending = false;
	EIFR = _BV(INTF0);
	if (on)
		EIMSK |= _BV(INT0);
	else
		EIMSK &= ~_BV(INT0);
	sei();
	sensor_mark_alive();
	sensor_temp_ok = false;   /* the last sensor sample may be from long ago */
}

/* Stuck data: the sample repeats the one before. Counted in data-readies since the data
 * last changed, not in samples checked: an overloaded loop skips some. */
static bool sensor_stuck(bool same)
{
	uint16_t n = config_fw.stuck_n;
	uint16_t k = same ? sensor_same + (uint8_t)(sensor_cur_n - sensor_prev_n) : 0;
	sensor_prev_n = sensor_cur_n;
	if (k < n) {
		sensor_same = k;
		return false;
	}
	sensor_same = n;   /* enough to know, and no overflow */
	return n != 0;     /* STUCK_N 0: never */
}

/* The die's temperature cannot jump between two samples (its thermal time constant is
 * seconds): a reading more than SENSOR_TEMP_STEP from the last plausible one is the chip or
 * the bus failing, until the readings are back. */
static bool sensor_temp_jumped(int16_t t)
{
	/* |t - sensor_temp| > STEP, modular: wrong only for a full-scale swing */
	uint16_t d = (uint16_t)t - (uint16_t)sensor_temp + SENSOR_TEMP_STEP;
	if (sensor_temp_ok && d > 2 * SENSOR_TEMP_STEP)
		return true;
	sensor_temp = t;
	sensor_temp_ok = true;
	return false;
}

void sensor_check(bool same, int16_t temp)
{
	if (sensor_stuck(same))
		sensor_raise(SENSOR_FAULT_STUCK);
	else if (sensor_temp_jumped(temp))   /* a stuck sample's temperature is no news */
		sensor_raise(SENSOR_FAULT_TEMP);
	else if (sensor_flt != SENSOR_FAULT_NONE && ++sensor_good >= SENSOR_GOOD_UP)
		sensor_flt = SENSOR_FAULT_NONE;
}

bool sensor_behind(void)
{
	return sensor_pending;
}

/* A burst read ends ~7.7k cycles after its data-ready at 400 kHz (RIG_TIMING's read stage);
 * the loop's longer pieces of work take up to ~3.5k with the interrupts. One begun later than
 * this would still run when the read ends, and delay the sample. */
#define SENSOR_LATE_START_AGE 4000

bool sensor_read_ending(void)
{
	return sensor_st == SENSOR_READING &&
	       (uint16_t)(clock_stamp() - sensor_cur_stamp) > SENSOR_LATE_START_AGE;
}

bool sensor_pending_work(void)
{
	return sensor_pending || sensor_st == SENSOR_READ_DONE ||
	       (sensor_st == SENSOR_READING && twi_state() != TWI_BUSY);
}

__attribute__((noinline))
bool sensor_poll(struct mpu_sample *s, struct sample_in *in)
{
	uint8_t idle_ticks = (uint8_t)(clock_tick - sensor_last_tick);
	switch (sensor_st) {
	case SENSOR_IDLE:
		if (!sensor_on)
			return false;
		sensor_isr_may_read = false;   /* the interrupt keeps off the bus while we look */
		if (sensor_st != SENSOR_IDLE)
			return false;              /* it has just started the read */
		if (!sensor_pending) {
			if (sensor_drdy_late()) {
				sensor_raise(SENSOR_FAULT_NO_DRDY);
				sensor_st = SENSOR_DOWN;
				return false;
			}
			sensor_dst = s;
			sensor_isr_may_read = true;
			if (!sensor_pending)
				return false;   /* the next data-ready starts its read itself */
			/* It came while we looked, and left the read to us. */
			sensor_isr_may_read = false;
		}
		cli();
		sensor_pending = false;
		sensor_cur_stamp = sensor_stamp;
		sensor_cur_ovr = sensor_ovr_new;
		sensor_ovr_new = false;
		sensor_cur_n = sensor_drdy_n;
		sei();
		sensor_dst = s;
		mpu_read_start((uint8_t *)s);
		sensor_st = SENSOR_READING;
		return false;
	case SENSOR_READING:
	case SENSOR_READ_DONE: {
		int8_t r = sensor_read_r;
		uint16_t t = sensor_read_t;
		if (sensor_st == SENSOR_READING) {
			sensor_read_arm();
			r = mpu_read_poll();
			if (r < 0)
				return false;
			t = twi_done_stamp();
		}
		sensor_st = SENSOR_IDLE;
		if (r == MPU_OK) {
			sensor_errs = 0;
			sensor_mark_alive();
			mpu_decode(sensor_dst);
			in->t_drdy = sensor_cur_stamp;
			in->t_read = t;
			in->flags = sensor_cur_ovr ? RIG_SAMPLE_OVERRUN : 0;
			return true;
		}
		/* The sample is lost; the next data-ready retries. */
		sensor_raise(sensor_fault_of((uint8_t)r));
		sensor_sample_end();
		if (++sensor_errs >= SENSOR_ERRS_DOWN)
			sensor_st = SENSOR_DOWN;
		return false;
	}
	default:
		if (sensor_pending) {
			sensor_pending = false;
			sensor_sample_end();
		}
		/* brought up again: "MPU6050 recovered" follows with its first sample */
		if (idle_ticks >= SENSOR_RETRY_TICKS)
			sensor_bringup();
		return false;
	}
}

void sensor_apply_offsets(struct mpu_sample *s)
{
	struct mpu_config c;
	config_chip(&c);   /* the chip may be absent on a bench that only injects */
	mpu_apply_offsets(s, CONFIG_OFFS, sensor_base, &c);
}
