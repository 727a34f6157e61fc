#include "sample.h"

#include "cal.h"
#include "clock.h"
#include "config.h"
#include "ins.h"
#include "sensor.h"
#include "stack.h"

#include <math.h>
#include <string.h>

ins_t sample_ins;
static uint8_t sample_src = RIG_SOURCE_SENSOR;
static bool sample_streaming = true;
static uint32_t sample_n;            /* samples processed since boot */
static uint32_t sample_inj_next;     /* injection index expected next */
static uint32_t sample_inj_lost;     /* injections skipped: the loop fell behind the link */
static uint8_t sample_tlm_k;         /* samples since the last RIG_SAMPLE */
static uint8_t sample_gcs_k;         /* position in the 50 Hz cycle of the GCS messages */
static struct mpu_sample sample_prev;
static uint16_t sample_same;         /* identical samples in a row */

static uint32_t sample_sum[SAMPLE_N_ST];
static uint16_t sample_max[SAMPLE_N_ST];
static uint16_t sample_stat_n;
static uint32_t sample_stat_t0;

#define SAMPLE_GCS_HZ 50

void sample_restart(void)
{
	/* ins_init() clears the state, the configuration in it included. */
	ins_config_t c = config_ins;
	ins_init(&sample_ins, &c);
}

void sample_zero_position(void)
{
	ins_zero_position(&sample_ins);
}

uint8_t sample_source(void)
{
	return sample_src;
}

void sample_set_source(uint8_t src)
{
	sample_src = src;
	sample_inj_next = 0;
	sensor_listen(src == RIG_SOURCE_SENSOR);
	sample_restart();
}

void sample_stream(bool on)
{
	sample_streaming = on;
}

uint32_t sample_count(void)
{
	return sample_n;
}

static void sample_send_record(const ins_output_t *o, const struct mpu_sample *s, uint32_t index,
			       uint16_t compute, uint16_t latency, uint8_t flags)
{
	mavlink_rig_sample_t p;
	p.sample = index;
	memcpy(p.pos, o->pos, sizeof p.pos);
	p.roll = o->roll;
	p.pitch = o->pitch;
	memcpy(p.acc, s->acc, sizeof p.acc);
	memcpy(p.gyro, s->gyro, sizeof p.gyro);
	memcpy(p.acc_f, o->acc_f, sizeof p.acc_f);
	memcpy(p.vel, o->vel, sizeof p.vel);
	p.compute_cycles = compute;
	p.latency_cycles = latency;
	p.flags = flags;
	MAV_TRY_SEND(RIG_SAMPLE, &p);
}

/* ATTITUDE, LOCAL_POSITION_NED and RAW_IMU at ~50 Hz each, on different samples so that no
 * sample carries more than one of them (at rates of 150 Hz and up). o: the outputs, computed
 * only if this sample carries a record or an ATTITUDE. */
static void sample_send_gcs(const ins_output_t *o, const struct mpu_sample *s)
{
	uint8_t n = (uint8_t)(config_ins.rate_hz / SAMPLE_GCS_HZ);
	uint8_t k = sample_gcs_k;
	sample_gcs_k = k + 1 >= n ? 0 : k + 1;
	uint32_t ms = clock_ms();
	if (k == 0 && o) {
		struct mpu_config c;
		config_chip(&c);
		/* rad/s per count: pi/180 / (LSB per dps) = (pi/18) / (LSB per dps x 10) */
		float k_rate = (float)(M_PI / 18) / mpu_gyro_lsb_per_dps_x10(c.fs_sel);
		mavlink_attitude_t p = {
			.time_boot_ms = ms,
			.roll = o->roll,
			.pitch = o->pitch,
			.yaw = 0,
			.rollspeed = s->gyro[0] * k_rate,
			.pitchspeed = s->gyro[1] * k_rate,
			.yawspeed = s->gyro[2] * k_rate,
		};
		MAV_TRY_SEND(ATTITUDE, &p);
	}
	if (k == n / 3) {
		mavlink_local_position_ned_t p = {
			.time_boot_ms = ms,
			.x = sample_ins.pos[0] * 1e-6f,
			.y = sample_ins.pos[1] * 1e-6f,
			.z = sample_ins.pos[2] * 1e-6f,
			.vx = sample_ins.vel[0] * 1e-4f,
			.vy = sample_ins.vel[1] * 1e-4f,
			.vz = sample_ins.vel[2] * 1e-4f,
		};
		MAV_TRY_SEND(LOCAL_POSITION_NED, &p);
	}
	if (k == 2 * n / 3) {
		mavlink_raw_imu_t p = {
			.time_usec = ms * 1000ULL,
			.xacc = s->acc[0], .yacc = s->acc[1], .zacc = s->acc[2],
			.xgyro = s->gyro[0], .ygyro = s->gyro[1], .zgyro = s->gyro[2],
			.xmag = 0, .ymag = 0, .zmag = 0,
			.id = 0,
			/* cdegC = (TEMP_OUT / 340 + 36.53) * 100; 0 means "no sensor", so 1 */
			.temperature = (int16_t)((int32_t)s->temp * 5 / 17 + 3653) ?: 1,
		};
		MAV_TRY_SEND(RAW_IMU, &p);
	}
}

static bool sample_saturated(const struct mpu_sample *s)
{
	for (uint8_t i = 0; i < 3; i++)
		if (s->acc[i] == INT16_MAX || s->acc[i] == INT16_MIN ||
		    s->gyro[i] == INT16_MAX || s->gyro[i] == INT16_MIN)
			return true;
	return false;
}

void sample_process(struct mpu_sample *s, uint16_t t_drdy, uint16_t t_read, uint32_t index,
		    uint8_t flags)
{
	uint16_t t[SAMPLE_N_ST];   /* end stamp of each stage */
	ins_raw_t raw;
	ins_output_t out;

	/* Stuck data: real sensors never repeat all 14 bytes for long (noise, temperature). */
	if (!memcmp(s, &sample_prev, sizeof *s)) {
		flags |= RIG_SAMPLE_STALE;
		if (sample_same < UINT16_MAX)
			sample_same++;
	} else {
		sample_same = 0;
		sample_prev = *s;
	}
	if (sample_src == RIG_SOURCE_SENSOR) {
		sensor_stuck(config_fw.stuck_n && sample_same >= config_fw.stuck_n);
		if (sensor_fault() != SENSOR_FAULT_NONE)
			flags |= RIG_SAMPLE_SENSOR_FAULT;
	}
	if (sample_saturated(s))
		flags |= RIG_SAMPLE_SATURATED;

	memcpy(raw.acc, s->acc, sizeof raw.acc);
	memcpy(raw.gyro, s->gyro, sizeof raw.gyro);
	raw.temp = s->temp;
	if (cal_running()) {
		flags |= RIG_SAMPLE_CALIBRATING;
		cal_feed(&raw);
	}

	ins_filter(&sample_ins, &raw);
	t[SAMPLE_ST_FILTER] = clock_stamp();
	ins_fuse(&sample_ins, &raw);
	t[SAMPLE_ST_FUSE] = clock_stamp();
	ins_integrate(&sample_ins);
	t[SAMPLE_ST_INTEGRATE] = clock_stamp();
	if (sample_ins.still)
		flags |= RIG_SAMPLE_STILL;

	/* Telemetry: roll/pitch (two atan2) are computed only for the samples that carry them. */
	bool record = sample_streaming && ++sample_tlm_k >= config_fw.tlm_div;
	bool have_out = record || sample_gcs_k == 0;
	if (have_out)
		ins_output(&sample_ins, &out);
	if (record) {
		sample_tlm_k = 0;
		sample_send_record(&out, s, index, (uint16_t)(t[SAMPLE_ST_INTEGRATE] - t_read),
				   (uint16_t)(t[SAMPLE_ST_INTEGRATE] - t_drdy), flags);
	}
	sample_send_gcs(have_out ? &out : NULL, s);
	t[SAMPLE_ST_TLM] = clock_stamp();
	sensor_sample_end();

	t[SAMPLE_ST_READ] = t_read;
	uint16_t prev = t_drdy;
	for (uint8_t i = 0; i < SAMPLE_ST_TOTAL; i++) {
		uint16_t d = t[i] - prev;
		prev = t[i];
		sample_sum[i] += d;
		if (d > sample_max[i])
			sample_max[i] = d;
	}
	uint16_t total = t[SAMPLE_ST_TLM] - t_read;
	sample_sum[SAMPLE_ST_TOTAL] += total;
	if (total > sample_max[SAMPLE_ST_TOTAL])
		sample_max[SAMPLE_ST_TOTAL] = total;
	sample_stat_n++;
	sample_n++;
}

void sample_on_inject(const mavlink_rig_inject_t *m)
{
	if (sample_src != RIG_SOURCE_INJECTION)
		return;
	/* The message's arrival is this sample's data-ready; there is no bus read. */
	uint16_t t = clock_stamp();
	uint8_t flags = RIG_SAMPLE_INJECTED;
	sensor_sample_begin();
	struct mpu_sample s;
	memcpy(s.acc, m->acc, sizeof s.acc);
	s.temp = m->temp;
	memcpy(s.gyro, m->gyro, sizeof s.gyro);
	sensor_apply_offsets(&s);
	if (m->sample > sample_inj_next && sample_inj_next) {
		/* Lost on the way in (RX ring full): the loop did not keep up. */
		flags |= RIG_SAMPLE_OVERRUN;
		sample_inj_lost += m->sample - sample_inj_next;
	}
	sample_inj_next = m->sample + 1;
	sample_process(&s, t, t, m->sample, flags);
}

void sample_send_timing(void)
{
	mavlink_rig_timing_t p;
	uint32_t now = clock_cycles();
	uint32_t elapsed = now - sample_stat_t0;
	uint32_t idle = clock_take_idle();
	sample_stat_t0 = now;
	p.samples = sample_n;
	p.overruns = sensor_overruns() + sample_inj_lost;
	for (uint8_t i = 0; i < SAMPLE_N_ST; i++) {
		p.stage_mean[i] = sample_stat_n ? (uint16_t)(sample_sum[i] / sample_stat_n) : 0;
		p.stage_max[i] = sample_max[i];
		sample_sum[i] = 0;
		sample_max[i] = 0;
	}
	sample_stat_n = 0;
	p.duty_permille = idle < elapsed ? (uint16_t)((elapsed - idle) / (elapsed / 1000)) : 0;
	p.stack_free = stack_free();
	MAV_TRY_SEND(RIG_TIMING, &p);
}
