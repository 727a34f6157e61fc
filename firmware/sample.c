#include "sample.h"

#include "cal.h"
#include "clock.h"
#include "config.h"
#include "flash.h"
#include "ins.h"
#include "ins_math.h"
#include "sensor.h"
#include "uart.h"
#include "stack.h"

#include <avr/pgmspace.h>
#include <math.h>
#include <stddef.h>
#include <string.h>

ins_t sample_ins;
static uint8_t sample_src = RIG_SOURCE_SENSOR;
/* The rig's instrument stream (SAMPLE_STREAM: a record per TLM_DIV samples and RIG_TIMING
 * each window), a RIG_TIMING asked for (SAMPLE_TIMING_ASKED) that goes without it, and the
 * second's HEARTBEAT gone, its SYS_STATUS not yet (SAMPLE_HEARTBEAT_SENT): bits of one byte. */
#define SAMPLE_STREAM 1
#define SAMPLE_TIMING_ASKED 2
#define SAMPLE_HEARTBEAT_SENT 4
static uint8_t sample_streaming = SAMPLE_STREAM;
static uint32_t sample_n;            /* samples processed since boot */
static uint32_t sample_inj_next;     /* injection index expected next */
static uint32_t sample_inj_lost;     /* injections skipped: the loop fell behind the link */
static uint8_t sample_tlm_k;         /* samples since the last RIG_SAMPLE */
static uint8_t sample_gcs_k;         /* position in the cycle of the GCS messages */
static uint8_t sample_gcs_n;         /* samples per cycle, and where in it the 2nd and 3rd go */
static uint8_t sample_gcs_at1, sample_gcs_at2;
static struct mpu_sample sample_prev;
static float sample_rad_per_count;   /* gyro scale for ATTITUDE */

static struct {
	uint32_t sum[SAMPLE_N_ST];
	uint16_t max[SAMPLE_N_ST];
} sample_st;                         /* per-stage statistics of the window */
static uint16_t sample_stat_n;
static uint8_t sample_stat_log2;     /* statistics window: 2^log2 samples, about a second */
static bool sample_stat_full;
static uint32_t sample_stat_t0;

/* A ground station's usual rate. At 50 Hz the three took ~5.5 points of CPU at 1 kHz (54.5 %
 * of duty without records against 49.0 % at 10 Hz, then), and went missing once a sample took
 * ~150 cycles longer (a chip clock ~1 % fast); at 10 Hz they all go at +300 (docs/interfaces.md). */
#define SAMPLE_GCS_HZ 10

/* The record of the last sample, due until sent by sample_telemetry(); a record still due
 * when the next sample is processed is dropped (counted with the link's drops): the samples
 * go first, the telemetry takes what CPU is left. */
static struct {
	uint32_t index;
	uint16_t compute, latency;
	uint8_t flags;
	bool due;
} sample_rec;

/* ins_init()'s float arithmetic, ~100 calls into avr-libc's float routines, inlined here: the
 * section's name sorts right after theirs (-Wl,--sort-section=name), so that the calls are
 * 2-byte rcalls (~250 B of flash less than where LTO put it). */
FLASH_LEAN __attribute__((section(".text.b_float_users")))
void sample_restart(void)
{
	/* ins_init() clears the state, the configuration in it included: it starts from a copy,
	 * kept in the idle calibration's memory rather than 162 bytes of stack. */
	ins_config_t *c = cal_scratch();
	*c = config_ins;
	ins_init(&sample_ins, c);
	sample_rec.due = false;   /* its outputs are gone with the old state */
	/* rad/s per gyro count: pi/180 / (LSB per dps) = (pi/18) / (LSB per dps x 10) */
	struct mpu_config chip;
	config_chip(&chip);
	sample_rad_per_count = (float)(M_PI / 18) / mpu_gyro_lsb_per_dps_x10(chip.fs_sel);
	/* The GCS messages' slots, divided once here rather than in the loop. */
	uint8_t n = (uint8_t)(config_ins.rate_hz / SAMPLE_GCS_HZ);
	sample_gcs_n = n;
	sample_gcs_at1 = (uint8_t)(n / 3u);   /* unsigned: no signed division routine */
	sample_gcs_at2 = (uint8_t)(2u * n / 3u);
	/* The power of two nearest the rate (1024 at 1 kHz): means are then shifts, not six
	 * 32-bit divisions in the loop. */
	uint8_t l = 0;
	while ((1u << (l + 1)) <= config_ins.rate_hz + config_ins.rate_hz / 2)
		l++;
	sample_stat_log2 = l;
}

__attribute__((noinline))
uint8_t sample_source(void)
{
	return sample_src;
}

void sample_set_source(uint8_t src)
{
	while (sample_telemetry())
		;   /* the old source's last frames go out first */
	sample_src = src;
	sample_inj_next = 0;
	/* The core's set-up first: a sample read meanwhile would be stale and find the CPU behind
	 * (its record dropped); sensor_listen() drops it, the new core starts on a fresh one. */
	sample_restart();
	sensor_listen(src == RIG_SOURCE_SENSOR);
}

void sample_stream(bool on)
{
	sample_streaming = (sample_streaming & ~SAMPLE_STREAM) | on;
}

uint32_t sample_count(void)
{
	return sample_n;
}

/* ATTITUDE, LOCAL_POSITION_NED and RAW_IMU at SAMPLE_GCS_HZ each, due on different samples so
 * that no sample brings more than one of them; sent from the state of
 * the moment, after the record. ATTITUDE takes three pieces of work: its pitch and its roll
 * (~1.3k cycles each: SAMPLE_TX_TILT, SAMPLE_TX_ROLL), then the message, so that each fits
 * where the loop has time at 1 kHz (the angles in one piece, ~6k cycles with the interrupts
 * that landed in it, made a sample late). */
enum { SAMPLE_TX_TILT, SAMPLE_TX_ROLL, SAMPLE_TX_ATTITUDE, SAMPLE_TX_POSITION, SAMPLE_TX_RAW,
       SAMPLE_TX_HEARTBEAT, SAMPLE_TX_TIMING, SAMPLE_TX_REPORT };
#define SAMPLE_TX_SLOW (1 << SAMPLE_TX_HEARTBEAT | 1 << SAMPLE_TX_TIMING | 1 << SAMPLE_TX_REPORT)
static uint8_t sample_gcs_due;   /* bit per SAMPLE_TX_: one load tests them all */
static float sample_roll, sample_pitch;   /* from the first two for SAMPLE_TX_ATTITUDE */
static ins_tilt_t sample_tilt_part;        /* from SAMPLE_TX_TILT for SAMPLE_TX_ROLL */

/* The slow messages go first in the same turns (SAMPLE_TX_SLOW): HEARTBEAT (due each second:
 * main.c), RIG_TIMING once its window is full, then the reports after it (sample_report: 1 the
 * drops, 2 the GCS messages skipped, 3 the receiver's pauses). In a loop short of CPU the
 * 10 Hz messages are due on every turn; behind them these found none there (the thesis's whole
 * configuration at 1 kHz with a record per sample: HEARTBEAT went 4.6 s without one, a ground
 * station's link lost, and the reports never went). */
static uint8_t sample_report;
static bool sample_send_slow(void);

/* GCS messages that were due again before the loop had a turn for them: best-effort, but
 * said (sample_send_slow), since a loop with a few hundred cycles less to spare at 1 kHz
 * sends few. */
static uint16_t sample_gcs_skipped;

static void sample_gcs_schedule(uint8_t bit)
{
	if (sample_gcs_due & bit)
		sample_gcs_skipped++;
	sample_gcs_due |= bit;
}

static void sample_schedule_gcs(void)
{
	uint8_t k = sample_gcs_k;
	sample_gcs_k = k + 1 >= sample_gcs_n ? 0 : k + 1;
	if (k == 0)
		sample_gcs_schedule(1 << SAMPLE_TX_TILT);
	if (k == sample_gcs_at1)
		sample_gcs_schedule(1 << SAMPLE_TX_POSITION);
	if (k == sample_gcs_at2)
		sample_gcs_schedule(1 << SAMPLE_TX_RAW);
}

static uint16_t sample_take_gcs_skipped(void)
{
	uint16_t n = sample_gcs_skipped;
	sample_gcs_skipped = 0;
	return n;
}

static bool sample_saturated(const struct mpu_sample *s)
{
	for (uint8_t i = 0; i < 3; i++)
		if (s->acc[i] == INT16_MAX || s->acc[i] == INT16_MIN ||
		    s->gyro[i] == INT16_MAX || s->gyro[i] == INT16_MIN)
			return true;
	return false;
}

/* A full window keeps still until sent: the means stay shifts of 2^l samples however late the
 * busy loop sends them (a division per stage took ~4k cycles, and made records late). */
static void sample_stat(uint8_t stage, uint16_t d)
{
	if (sample_stat_full)
		return;
	sample_st.sum[stage] += d;
	if (d > sample_st.max[stage])
		sample_st.max[stage] = d;
}

/* noinline, like sample_send(): inlined, the message's struct would hold its stack slot
 * under the caller's, in 2 KB of SRAM. The record of the last sample. */
__attribute__((noinline))
static void sample_send_record(const ins_output_t *o)
{
	const struct mpu_sample *s = &sample_prev;
	mavlink_rig_sample_t p;
	/* acc_f, vel are laid out alike in both: one copy, not two */
	_Static_assert(offsetof(ins_output_t, vel) == offsetof(ins_output_t, acc_f) + 6 &&
		       offsetof(mavlink_rig_sample_t, vel) == offsetof(mavlink_rig_sample_t, acc_f) + 6,
		       "layouts");
	p.sample = sample_rec.index;
	memcpy(p.pos, o->pos, sizeof p.pos);
	for (uint8_t i = 0; i < 3; i++)   /* Q30 -> Q14: the upper word, rounded */
		p.up[i] = (int16_t)((o->grav[i] + 32768L) >> 16);
	memcpy(p.acc, s->acc, sizeof p.acc);
	memcpy(p.gyro, s->gyro, sizeof p.gyro);
	memcpy(p.acc_f, o->acc_f, 12);
	p.compute_cycles = sample_rec.compute;
	p.latency_cycles = sample_rec.latency;
	p.flags = sample_rec.flags;
	MAV_TRY_SEND(RIG_SAMPLE, &p);
}

/* The three GCS messages from one frame and one send (noinline, as above); the counts are
 * sample_prev's. */
__attribute__((noinline))
static void sample_send(uint8_t what)
{
	const struct mpu_sample *s = &sample_prev;
	union {
		mavlink_attitude_t att;
		mavlink_local_position_ned_t pos;
		mavlink_raw_imu_t raw;
	} p;
	uint16_t id, lc;
	uint32_t ms = clock_ms();
	if (what == SAMPLE_TX_ATTITUDE) {
		p.att.time_boot_ms = ms;
		p.att.roll = sample_roll;
		p.att.pitch = sample_pitch;
		p.att.yaw = 0;
		uint8_t n = 3;
		__asm__("" : "+r"(n));   /* opaque count: a loop, not three unrolled float calls */
		for (uint8_t i = 0; i < n; i++)   /* rollspeed, pitchspeed, yawspeed */
			(&p.att.rollspeed)[i] = s->gyro[i] * sample_rad_per_count;
		id = MAVLINK_MSG_ID_ATTITUDE;
		lc = MAV_LEN_CRC(ATTITUDE);
	} else if (what == SAMPLE_TX_POSITION) {
		p.pos.time_boot_ms = ms;
		for (uint8_t i = 0; i < 3; i++) {
			(&p.pos.x)[i] = sample_ins.pos[i] * 1e-6f;    /* um -> m */
			(&p.pos.vx)[i] = sample_ins.vel[i] * 1e-4f;   /* 0.1 mm/s -> m/s */
		}
		id = MAVLINK_MSG_ID_LOCAL_POSITION_NED;
		lc = MAV_LEN_CRC(LOCAL_POSITION_NED);
	} else {
		p.raw = (mavlink_raw_imu_t){
			.time_usec = (uint64_t)ms * 1000u,
			.xacc = s->acc[0], .yacc = s->acc[1], .zacc = s->acc[2],
			.xgyro = s->gyro[0], .ygyro = s->gyro[1], .zgyro = s->gyro[2],
			.xmag = 0, .ymag = 0, .zmag = 0,
			.id = 0,
			/* cdegC = TEMP_OUT / 3.4 + 3653, 1/3.4 as 19275 / 65536 (no division); 0
			 * would mean "no sensor", so 1 */
			.temperature = (int16_t)(((int32_t)s->temp * 19275 >> 16) + 3653) ?: 1,
		};
		id = MAVLINK_MSG_ID_RAW_IMU;
		lc = MAV_LEN_CRC(RAW_IMU);
	}
	mav_try_send(id, &p, lc);
}

__attribute__((noinline))   /* as sample_send() */
static void sample_tilt(void)
{
	int32_t g[3];
	ins_gravity(&sample_ins, g);
	sample_pitch = ins_tilt_pitch(g, &sample_tilt_part);
}

/* Out of line: its registers and ins_output_t are saved and set up only when a record goes
 * out, not on each of the loop's turns (avr-gcc saves them all on entry). */
__attribute__((noinline))
static void sample_telemetry_record(void)
{
	sample_rec.due = false;
	uint16_t t0 = clock_stamp();
	ins_output_t out;
	ins_output(&sample_ins, &out);
	sample_send_record(&out);
	uint16_t d = clock_stamp() - t0;
	sample_stat(SAMPLE_ST_TLM, d);
	sample_stat(SAMPLE_ST_TOTAL, sample_rec.compute + d);
}

static uint16_t sample_piece_at, sample_end_at;   /* clock_stamp() at the last piece, sample */

bool sample_piece_free(void)
{
	/* From 500 Hz one a millisecond: at 1 kHz one a sample period. (Below, the loop has time
	 * for them back to back.) Nor before a heavy sample (a block's end, a zero-velocity
	 * update: ins_heavy_next) while samples come: its work and record leave no time to spare
	 * (a piece beside a ZUPT made samples late). After ~4 ms of neither, the 16-bit stamps
	 * wrap and may hold a piece up for a millisecond. */
	uint16_t now = clock_stamp();
	if (config_ins.rate_hz >= 500 && (uint16_t)(now - sample_piece_at) < CLOCK_CYCLES_PER_MS)
		return false;
	return !((uint16_t)(now - sample_end_at) < CLOCK_CYCLES_PER_MS &&
		 ins_heavy_next(&sample_ins));
}

void sample_piece_take(void)
{
	sample_piece_at = clock_stamp();
}

bool sample_telemetry(void)
{
	/* After a record, a piece of work may follow at once unless a sample waits: at 1 kHz a
	 * piece's turn ends ~600 cycles after the record's, and the loop's way back here took
	 * ~200 of them. */
	bool sent = sample_rec.due;
	if (sent) {
		sample_telemetry_record();
		if (sensor_pending_work())
			return true;
	}
	uint8_t due = sample_gcs_due;
	if (!due || sensor_read_ending() || !sample_piece_free())
		return sent;
	if ((due & SAMPLE_TX_SLOW) && sample_send_slow()) {
		sample_piece_take();
		return true;
	}
	due = sample_gcs_due;   /* the slow bits as sample_send_slow() left them */
	if (!(due & ~SAMPLE_TX_SLOW))
		return sent;
	sample_piece_take();
	/* The attitude's pieces oldest first: a new TILT never runs into one under way. */
	if (!(due & (1 << SAMPLE_TX_ATTITUDE))) {
		if (due & (1 << SAMPLE_TX_ROLL)) {
			sample_gcs_due = (due & ~(1 << SAMPLE_TX_ROLL)) | 1 << SAMPLE_TX_ATTITUDE;
			sample_roll = ins_tilt_roll(&sample_tilt_part);
			return true;
		}
		if (due & (1 << SAMPLE_TX_TILT)) {
			sample_gcs_due = (due & ~(1 << SAMPLE_TX_TILT)) | 1 << SAMPLE_TX_ROLL;
			sample_tilt();
			return true;
		}
	}
	uint8_t what = due & (1 << SAMPLE_TX_ATTITUDE) ? SAMPLE_TX_ATTITUDE :
		       due & (1 << SAMPLE_TX_POSITION) ? SAMPLE_TX_POSITION : SAMPLE_TX_RAW;
	sample_gcs_due = due & ~(1 << what);
	sample_send(what);
	return true;
}

/* The window ends: its RIG_TIMING is due (sent if the stream is on, or it was asked for). */
static void sample_window_end(void)
{
	sample_stat_full = true;
	sample_gcs_due |= 1 << SAMPLE_TX_TIMING;
}

__attribute__((noinline))
void sample_process(struct mpu_sample *s, uint16_t t_drdy, uint16_t t_read, uint32_t index,
		    uint8_t flags)
{
	uint16_t t0, t_f, t_u, t_i;
	ins_raw_t raw;

	/* Compute starts here: the read may have ended while the CPU was busy with telemetry.
	 * Telemetry waits until the estimate is ready: its interrupts do not land in between. */
	uart_tx_hold();
	t0 = clock_stamp();
	if (sample_rec.due) {
		/* the last record never found the CPU: this sample goes first, and its fields
		 * take the record's place (below), so the record is not sent late either */
		sample_rec.due = false;
		mav_count_drop();
	}
	memcpy(raw.acc, s->acc, sizeof raw.acc);
	memcpy(raw.gyro, s->gyro, sizeof raw.gyro);
	raw.temp = s->temp;
	if (cal_running()) {
		flags |= RIG_SAMPLE_CALIBRATING;
		cal_feed(&raw);
	}

	ins_filter(&sample_ins, &raw);
	t_f = clock_stamp();
	ins_fuse(&sample_ins, &raw);
	t_u = clock_stamp();
	ins_integrate(&sample_ins);
	t_i = clock_stamp();
	uart_tx_release();
	/* The estimate is ready. Then the checks, which only flag (the record, the sensor's
	 * health), before the bus may read the next sample into s. Stuck data: real sensors never
	 * repeat all 14 bytes for long (noise, temperature). sample_prev is this sample
	 * afterwards, for the record. */
	if (sample_ins.still)
		flags |= RIG_SAMPLE_STILL;
	bool same = !memcmp(s, &sample_prev, sizeof *s);
	if (same)
		flags |= RIG_SAMPLE_STALE;
	else
		sample_prev = *s;
	if (sample_src == RIG_SOURCE_SENSOR) {
		sensor_check(same, s->temp);
		if (sensor_fault() != SENSOR_FAULT_NONE)
			flags |= RIG_SAMPLE_SENSOR_FAULT;
	}
	if (sample_saturated(s))
		flags |= RIG_SAMPLE_SATURATED;
	/* The sample is done, its record goes out next. The work of a block's end (its state
	 * for the next sample) comes after: not in this sample's latency, nor in its compute. */
	bool behind = sample_src == RIG_SOURCE_SENSOR && sensor_behind();
	sensor_sample_end();
	bool block_end = ins_update(&sample_ins);

	sample_stat(SAMPLE_ST_READ, t_read - t_drdy);
	sample_stat(SAMPLE_ST_FILTER, t_f - t0);
	sample_stat(SAMPLE_ST_FUSE, t_u - t_f);
	sample_stat(SAMPLE_ST_INTEGRATE, t_i - t_u);
	/* Every sample's record fields, whether its record goes or not: an emulator's probes
	 * read them from here (rig.probes; ~20 cycles a sample), so a firmware sending one record
	 * in 255, as in service, is still observed sample by sample. */
	sample_rec.index = index;
	sample_rec.compute = t_i - t0;
	sample_rec.latency = t_i - t_drdy;
	sample_rec.flags = flags;
	if ((sample_streaming & SAMPLE_STREAM) && ++sample_tlm_k >= config_fw.tlm_div) {
		sample_tlm_k = 0;
		if (behind) {
			/* The next data-ready came while this sample was in process: its record would
			 * delay the next samples, which come first. Counted; the host sees the gap. */
			mav_count_drop();
		} else {
			sample_rec.due = true;
		}
	}
	sample_schedule_gcs();
	sample_n++;
	sample_end_at = clock_stamp();
	if (block_end)
		sample_piece_at = sample_end_at;   /* the block's work was this period's piece */
	if (!sample_stat_full && ++sample_stat_n >> sample_stat_log2)
		sample_window_end();
}

/* The last RIG_INJECT, due for the main loop (processed from the mav_poll() call it came in,
 * the sample's stack frames would sit on top of the parser's). It stays where the parser put
 * it, in mav.c's frame buffer: the loop processes a sample due before it parses again. */
static const mavlink_rig_inject_t *sample_inj;
static uint16_t sample_inj_t;

void sample_on_inject(const mavlink_rig_inject_t *m)
{
	if (sample_src != RIG_SOURCE_INJECTION)
		return;
	/* The message's arrival is this sample's data-ready; there is no bus read. */
	sample_inj_t = clock_stamp();
	sample_inj = m;
	sensor_sample_begin();
}

bool sample_injection_due(void)
{
	return sample_inj;
}

__attribute__((noinline))
bool sample_injected(struct mpu_sample *s, struct sample_in *in)
{
	const mavlink_rig_inject_t *m = sample_inj;
	if (!m)
		return false;
	sample_inj = NULL;
	uint32_t k = m->sample;
	in->flags = RIG_SAMPLE_INJECTED;
	if (k > sample_inj_next && sample_inj_next) {
		/* Lost on the way in (RX ring full): the loop did not keep up. */
		in->flags |= RIG_SAMPLE_OVERRUN;
		sample_inj_lost += k - sample_inj_next;
	}
	sample_inj_next = k + 1;
	in->t_drdy = in->t_read = sample_inj_t;   /* no bus read */
	in->index = k;
	memcpy(s->acc, m->acc, sizeof s->acc);
	s->temp = m->temp;
	memcpy(s->gyro, m->gyro, sizeof s->gyro);
	sensor_apply_offsets(s);
	return true;
}

void sample_request_timing(void)
{
	sample_streaming |= SAMPLE_TIMING_ASKED;
	sample_window_end();
}

/* Out of line, like sample_send(), and behind sample_send_slow()'s test: entered once a
 * second, not on every turn of the loop. */
__attribute__((noinline))
static void sample_send_timing(void)
{
	mavlink_rig_timing_t p;
	uint32_t now = clock_cycles();
	uint32_t elapsed = now - sample_stat_t0;
	uint32_t idle = clock_take_idle();
	uint8_t l = sample_stat_log2;
	sample_stat_t0 = now;
	p.samples = sample_n;
	p.overruns = sensor_overruns() + sample_inj_lost;
	/* A window of exactly 2^l shifts; one cut short by a request divides. */
	bool whole = sample_stat_n == 1u << l;
	for (uint8_t i = 0; i < SAMPLE_N_ST; i++)
		p.stage_mean[i] = whole ? (uint16_t)(sample_st.sum[i] >> l) :
			sample_stat_n ? (uint16_t)(sample_st.sum[i] / sample_stat_n) : 0;
	memcpy(p.stage_max, sample_st.max, sizeof p.stage_max);
	memset(&sample_st, 0, sizeof sample_st);
	sample_stat_n = 0;
	sample_stat_full = false;
	/* busy / elapsed from their top 15 bits, one 16-bit division (two 32-bit ones took ~1.3k
	 * cycles) */
	uint32_t busy = idle < elapsed ? elapsed - idle : 0;
	while (elapsed >= 32768u) {
		elapsed >>= 1;
		busy >>= 1;
	}
	p.duty_permille = (uint16_t)(((uint32_t)ins_div_q15((uint16_t)busy, (uint16_t)elapsed) * 1000u +
				      16384u) >> 15);
	p.stack_free = stack_free_last();
	if (sample_streaming & (SAMPLE_STREAM | SAMPLE_TIMING_ASKED)) {   /* or asked for */
		sample_streaming &= ~SAMPLE_TIMING_ASKED;
		MAV_SEND(RIG_TIMING, &p);   /* there is room: sample_send_slow() */
	}
}

void sample_heartbeat(void)
{
	sample_gcs_due |= 1 << SAMPLE_TX_HEARTBEAT;
}

static const char sample_txt_drops[] PROGMEM = "telemetry behind: %u frames dropped";
static const char sample_txt_skipped[] PROGMEM = "GCS messages skipped: %u";
static const char sample_txt_pauses[] PROGMEM = "link noise: receiver paused %u times";
static const char *const sample_reports[] PROGMEM = {
	sample_txt_drops, sample_txt_skipped, sample_txt_pauses,
};
/* What they are: records and frames lost to the stream (INFO), the best-effort 10 Hz messages
 * (DEBUG), noise on the line (WARNING: a link to look at). */
static const uint8_t sample_report_severity[] PROGMEM = {
	MAV_SEVERITY_INFO, MAV_SEVERITY_DEBUG, MAV_SEVERITY_WARNING,
};
/* Without the instrument stream (in service) the reports go every SAMPLE_QUIET_WINDOWS windows
 * (~8 s), their counts summed meanwhile: a console is not a log. With it, every window: the
 * rig counts them against the stream. */
#define SAMPLE_QUIET_WINDOWS 8

static bool sample_sensor_bad(void)
{
	return sample_src == RIG_SOURCE_SENSOR && sensor_fault() != SENSOR_FAULT_NONE;
}

/* HEARTBEAT or SYS_STATUS, from one buffer (their fields other than these are 0).
 * HEARTBEAT: a generic component (no autopilot of a known kind, no modes), CRITICAL with a
 * sensor fault, CALIBRATING during a calibration, else STANDBY: idle. SYS_STATUS without its
 * extensions: the MPU6050's accelerometer and gyro present and enabled, healthy unless it has a
 * fault; no other part has an error (health bit 1: stations such as MAVProxy take a clear bit
 * of an absent part, the geofence's, for a failure); no load figure, no battery (UINT16_MAX,
 * -1, -1). */
#define SAMPLE_SENSORS (MAV_SYS_STATUS_SENSOR_3D_GYRO | MAV_SYS_STATUS_SENSOR_3D_ACCEL)
__attribute__((noinline))
FLASH_LEAN static void sample_send_health(bool heartbeat)
{
	uint8_t p[MAVLINK_MSG_ID_SYS_STATUS_MIN_LEN];
	_Static_assert(MAV_TYPE_GENERIC == 0 && MAV_AUTOPILOT_GENERIC == 0 &&
		       offsetof(mavlink_heartbeat_t, system_status) == 7 &&
		       offsetof(mavlink_heartbeat_t, mavlink_version) == 8 &&
		       SAMPLE_SENSORS < 256 &&
		       offsetof(mavlink_sys_status_t, onboard_control_sensors_enabled) == 4 &&
		       offsetof(mavlink_sys_status_t, onboard_control_sensors_health) == 8 &&
		       offsetof(mavlink_sys_status_t, load) == 12 &&
		       offsetof(mavlink_sys_status_t, voltage_battery) == 14 &&
		       offsetof(mavlink_sys_status_t, current_battery) == 16 &&
		       offsetof(mavlink_sys_status_t, battery_remaining) == sizeof p - 1, "layouts");
	bool bad = sample_sensor_bad();
	memset(p, 0, sizeof p);
	if (heartbeat) {
		p[7] = bad ? MAV_STATE_CRITICAL : cal_running() ? MAV_STATE_CALIBRATING :
			MAV_STATE_STANDBY;
		p[8] = MAVLINK_VERSION;
		MAV_SEND(HEARTBEAT, p);
		return;
	}
	memset(p + 8, 0xFF, 10);   /* health, load, voltage, current */
	p[12] = p[13] = 0;
	p[sizeof p - 1] = 0xFF;
	p[0] = p[4] = SAMPLE_SENSORS;
	if (bad)
		p[8] = (uint8_t)~SAMPLE_SENSORS;
	mav_send(MAVLINK_MSG_ID_SYS_STATUS, p, sizeof p | (uint16_t)MAVLINK_MSG_ID_SYS_STATUS_CRC << 8);
}

void sample_send_sys_status(void)
{
	sample_send_health(false);
}

/* The first slow message due that the TX ring has room for (HEARTBEAT's beside a record):
 * waiting in the send, the loop would leave the next sample unread. True if one went. */
__attribute__((noinline))
static bool sample_send_slow(void)
{
	uint8_t due = sample_gcs_due;
	/* HEARTBEAT, then SYS_STATUS in a turn of its own (SAMPLE_HEARTBEAT_SENT), each second;
	 * idle, the unit is on standby */
	if (due & 1 << SAMPLE_TX_HEARTBEAT) {
		if (!(sample_streaming & SAMPLE_HEARTBEAT_SENT)) {
			if (MAV_ROOM_BESIDE_RECORD(HEARTBEAT)) {
				sample_streaming |= SAMPLE_HEARTBEAT_SENT;
				sample_send_health(true);
				return true;
			}
		} else if (mav_room(MAVLINK_MSG_ID_SYS_STATUS_MIN_LEN)) {   /* as RIG_TIMING */
			sample_streaming &= ~SAMPLE_HEARTBEAT_SENT;
			sample_gcs_due = due & ~(1 << SAMPLE_TX_HEARTBEAT);
			sample_send_sys_status();
			return true;
		}
	}
	if ((due & 1 << SAMPLE_TX_TIMING) && mav_room(MAVLINK_MSG_ID_RIG_TIMING_LEN)) {
		bool stream = sample_streaming & SAMPLE_STREAM;
		sample_send_timing();
		due &= ~(1 << SAMPLE_TX_TIMING);
		/* the reports from the first, unless the last window's are still under way: each
		 * takes its count whenever it goes */
		if (!(due & 1 << SAMPLE_TX_REPORT) &&
		    (stream || !((uint8_t)(sample_n >> sample_stat_log2) % SAMPLE_QUIET_WINDOWS))) {
			sample_report = 1;
			due |= 1 << SAMPLE_TX_REPORT;
		}
		sample_gcs_due = due;
		return true;
	}
	while ((sample_gcs_due & 1 << SAMPLE_TX_REPORT) && mav_room(MAVLINK_MSG_ID_STATUSTEXT_LEN)) {
		uint8_t r = sample_report;
		sample_report = r + 1;
		if (r == 3)
			sample_gcs_due &= ~(1 << SAMPLE_TX_REPORT);
		uint16_t n = r == 1 ? mav_take_drops() :
			     r == 2 ? sample_take_gcs_skipped() : mav_take_rx_pauses();
		if (n) {
			mav_statustext_P(pgm_read_byte(&sample_report_severity[r - 1]),
					 (const char *)pgm_read_word(&sample_reports[r - 1]), n);
			return true;
		}
	}
	return false;
}
