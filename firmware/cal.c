#include "cal.h"

#include "config.h"
#include "flash.h"
#include "ins.h"
#include "mav.h"
#include "sample.h"
#include "sensor.h"

#include <string.h>

static ins_cal_t cal;
static bool cal_on;
static uint8_t cal_ev;                /* last event the sample path saw, for cal_poll() */
static bool cal_ev_new;
static uint8_t cal_sys, cal_comp;
static int16_t cal_prev[6];           /* registers before the start, restored on failure */

bool cal_running(void)
{
	return cal_on;
}

ins_config_t *cal_scratch(void)
{
	_Static_assert(sizeof cal >= sizeof(ins_config_t), "scratch too small");
	return (ins_config_t *)(void *)&cal;
}

/* off: acc_offset followed by gyro_offset (config.c checks the layouts). */
static void cal_offsets_to_chip(const int16_t *off)
{
	memcpy(CONFIG_OFFS, off, CONFIG_OFFS_SIZE);
	sensor_write_offsets();
}

__attribute__((noinline))
static void cal_ack(uint8_t result, uint8_t progress)
{
	mav_command_ack(MAV_CMD_PREFLIGHT_CALIBRATION, result, progress, cal_sys, cal_comp);
}

bool cal_start(uint8_t sys, uint8_t comp)
{
	if (cal_on)
		return false;
	memcpy(cal_prev, CONFIG_OFFS, CONFIG_OFFS_SIZE);
	ins_cal_start(&cal, (ins_cal_mode_t)config_fw.cal_mode, config_ins.cal.acc_offset,
		      config_ins.cal.gyro_offset, config_ins.acc_fs_g, config_ins.gyro_fs_dps);
	cal_sys = sys;
	cal_comp = comp;
	cal_ev_new = false;
	cal_on = true;
	cal_ack(MAV_RESULT_IN_PROGRESS, 0);
	return true;
}

void cal_cancel(void)
{
	if (!cal_on)
		return;
	cal_on = false;
	cal_offsets_to_chip(cal_prev);
}

FLASH_LEAN void cal_feed(const ins_raw_t *raw)
{
	/* One event per sample at most; the main loop handles it before the next sample. */
	ins_cal_event_t ev = ins_cal_feed(&cal, raw);
	if (ev != INS_CAL_EV_RUNNING) {
		cal_ev = ev;
		cal_ev_new = true;
	}
}

/* iteration: the one that ended (after ITERATION_DONE the core already counts the next). */
static void cal_send_status(uint8_t iteration)
{
	const ins_cal_status_t *st = &cal.status;
	mavlink_rig_cal_status_t p;
	p.samples = st->samples;
	/* accel then gyro, next to each other in both: one copy per pair */
	_Static_assert(offsetof(ins_cal_status_t, gyro_mean) == offsetof(ins_cal_status_t, acc_mean) + 12 &&
		       offsetof(ins_cal_status_t, gyro_residual) == offsetof(ins_cal_status_t, acc_residual) + 12 &&
		       offsetof(mavlink_rig_cal_status_t, gyro_mean) == offsetof(mavlink_rig_cal_status_t, acc_mean) + 12 &&
		       offsetof(mavlink_rig_cal_status_t, gyro_residual) == offsetof(mavlink_rig_cal_status_t, acc_residual) + 12 &&
		       offsetof(mavlink_rig_cal_status_t, gyro_offset) == offsetof(mavlink_rig_cal_status_t, acc_offset) + 6,
		       "layouts");
	memcpy(p.acc_mean, st->acc_mean, 24);
	memcpy(p.acc_residual, st->acc_residual, 24);
	memcpy(p.acc_offset, st->acc_offset, 12);
	p.state = st->state;
	p.mode = st->mode;
	p.iteration = iteration;
	p.ready = st->ready;
	MAV_SEND(RIG_CAL_STATUS, &p);
}

__attribute__((noinline))
void cal_poll(void)
{
	if (!cal_on || !cal_ev_new)
		return;
	cal_ev_new = false;
	switch (cal_ev) {
	case INS_CAL_EV_ITERATION_DONE:
		cal_offsets_to_chip(cal.status.acc_offset);
		cal_send_status(cal.status.iteration - 1);
		return;
	case INS_CAL_EV_CONVERGED:
		config_ins.cal = cal.result;
		cal_offsets_to_chip(cal.result.acc_offset);
		cal_on = false;
		cal_send_status(cal.status.iteration);
		cal_ack(MAV_RESULT_ACCEPTED, 100);
		sample_restart();   /* the core starts over with the new calibration (last: it
				     * takes cal's memory as scratch) */
		return;
	default:   /* failed: moved or no convergence */
		cal_cancel();
		cal_send_status(cal.status.iteration);
		mav_statustext_P(MAV_SEVERITY_WARNING, PSTR("calibration failed: %S"),
				 cal_ev == INS_CAL_EV_FAILED_MOVED ? PSTR("the unit moved") :
				 PSTR("no convergence"));
		cal_ack(MAV_RESULT_FAILED, 0);
		return;
	}
}

/* The scale fit is the host's (rig/scale.py): the firmware only checks, applies and keeps it.
 * Accel and gyro lie side by side in ins_cal_result_t, so the sensor number is an offset. */
#define CAL_Q14_ONE 16384
#define CAL_Q14_MAX (CAL_Q14_ONE + CAL_Q14_ONE / 4)   /* +-1.25 keeps the core's int16
							* coefficients in range */
_Static_assert(offsetof(ins_cal_result_t, gyro_matrix) == offsetof(ins_cal_result_t, acc_matrix) + 36 &&
	       offsetof(ins_cal_result_t, gyro_residual) == offsetof(ins_cal_result_t, acc_residual) + 12,
	       "cal_on_set");

void cal_on_set(const mavlink_rig_cal_set_t *m)
{
	uint8_t sensor = m->sensor;
	if (cal_on || sensor > 1)
		return;
	for (uint8_t i = 0; i < 9; i++)
		if (m->matrix[i] > CAL_Q14_MAX || m->matrix[i] < -CAL_Q14_MAX)
			return;
	float *mat = config_ins.cal.acc_matrix + 9 * sensor;
	for (uint8_t i = 0; i < 9; i++)
		mat[i] = m->matrix[i] * (1.0f / CAL_Q14_ONE);
	memcpy(config_ins.cal.acc_residual + 3 * sensor, m->residual, sizeof m->residual);
	config_ins.cal.clock_ppm = m->clock_ppm;
	sample_restart();
	MAV_SEND(RIG_CAL_SET, m);
}
