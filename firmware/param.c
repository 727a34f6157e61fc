#include "param.h"

#include "config.h"
#include "flash.h"
#include "ins_seed.h"
#include "mav.h"
#include "cal.h"
#include "sample.h"
#include "sensor.h"
#include "store.h"
#include "uart.h"

#include <avr/pgmspace.h>
#include <string.h>

/* What a change needs redone. */
#define PA_CHIP  1   /* MPU6050 registers */
#define PA_CORE  2   /* the estimation core restarts from the new config */
#define PA_BAUD  4

/* Value checks beyond [lo, hi], in the high nibble of param_def.how: a set of values (the
 * first three, param_sets) or the UART's rates. */
#define PC_RANGE   0x00
#define PC_RATE    0x10
#define PC_ACC_FS  0x20
#define PC_GYR_FS  0x30
#define PC_BAUD    0x40

/* The name is in param_names (same order). The longest has 12 characters (MAVLink allows 16);
 * the layout CRC takes each as 13 bytes, zero-padded. */
#define PARAM_NAME_LEN 13

struct param_def {
	void *var;
	uint8_t lo, hi;      /* limits, as indices into param_limits */
	uint8_t type;        /* MAV_PARAM_TYPE_*; integers travel as their value in the float */
	uint8_t how;         /* PC_* | PA_* */
};

/* The distinct limits of the table, by index (a byte each in param_def). */
enum {
	L_100,
	L_1000,
	L_2,
	L_16,
	L_250,
	L_2000,
	L_0,
	L_6,
	L_1,
	L_3,
	L_SMA,
	L_1em6,
	L_1e6,
	L_32767,
	L_1em9,
	L_10,
	L_0_1,
	L_0_01,
	L_10000,
	L_255,
	L_60000,
	L_115200,
	L_1000000,
};
static const float param_limits[] PROGMEM = {
	[L_100] = 100,
	[L_1000] = 1000,
	[L_2] = 2,
	[L_16] = 16,
	[L_250] = 250,
	[L_2000] = 2000,
	[L_0] = 0,
	[L_6] = 6,
	[L_1] = 1,
	[L_3] = 3,
	[L_SMA] = INS_SMA_MAX,
	[L_1em6] = 1e-6f,
	[L_1e6] = 1e6f,
	[L_32767] = 32767,
	[L_1em9] = 1e-9f,
	[L_10] = 10,
	[L_0_1] = 0.1f,
	[L_0_01] = 0.01f,
	[L_10000] = 10000,
	[L_255] = 255,
	[L_60000] = 60000,
	[L_115200] = 115200,
	[L_1000000] = 1000000,
};

#define PARAM_LIST(X) \
	X("RATE_HZ", config_ins.rate_hz, UINT16, L_100, L_1000, PC_RATE, PA_CHIP | PA_CORE) \
	X("ACC_FS", config_ins.acc_fs_g, UINT8, L_2, L_16, PC_ACC_FS, PA_CHIP | PA_CORE) \
	X("GYR_FS", config_ins.gyro_fs_dps, UINT16, L_250, L_2000, PC_GYR_FS, PA_CHIP | PA_CORE) \
	X("DLPF_CFG", config_fw.dlpf_cfg, UINT8, L_0, L_6, PC_RANGE, PA_CHIP) \
	/* the seed pipeline only where it is built (INS_NO_SEED leaves it out of the Uno's) */ \
	X("PIPELINE", config_ins.pipeline, UINT8, L_0, INS_SEED_BUILT ? L_1 : L_0, PC_RANGE, PA_CORE) \
	X("FILTER", config_ins.filter, UINT8, L_0, L_3, PC_RANGE, PA_CORE) \
	X("SMA_N", config_ins.sma_n, UINT8, L_1, L_SMA, PC_RANGE, PA_CORE) \
	X("KF_Q", config_ins.kalman_q, REAL32, L_1em6, L_1e6, PC_RANGE, PA_CORE) \
	X("KF_R", config_ins.kalman_r, REAL32, L_1em6, L_1e6, PC_RANGE, PA_CORE) \
	X("NF_HI", config_ins.noise_big, INT16, L_1, L_32767, PC_RANGE, PA_CORE) \
	X("NF_LO", config_ins.noise_small, INT16, L_0, L_32767, PC_RANGE, PA_CORE) \
	X("NF_NPL", config_ins.noise_npl, REAL32, L_0, L_1, PC_RANGE, PA_CORE) \
	X("ATT_Q_ANG", config_ins.att_q_angle, REAL32, L_1em9, L_10, PC_RANGE, PA_CORE) \
	X("ATT_Q_BIAS", config_ins.att_q_bias, REAL32, L_1em9, L_10, PC_RANGE, PA_CORE) \
	X("ATT_R", config_ins.att_r, REAL32, L_1em9, L_100, PC_RANGE, PA_CORE) \
	X("ZUPT_ACC_MG", config_ins.still_acc_mg, REAL32, L_0_1, L_1000, PC_RANGE, PA_CORE) \
	X("ZUPT_GYR_DPS", config_ins.still_gyro_dps, REAL32, L_0_01, L_100, PC_RANGE, PA_CORE) \
	X("ZUPT_MS", config_ins.still_ms, UINT16, L_1, L_10000, PC_RANGE, PA_CORE) \
	X("DRIFT_MODE", config_ins.drift, UINT8, L_0, L_2, PC_RANGE, PA_CORE) \
	X("DRIFT_ALPHA", config_ins.slowpass_alpha, REAL32, L_0, L_1, PC_RANGE, PA_CORE) \
	X("CAL_MODE", config_fw.cal_mode, UINT8, L_0, L_1, PC_RANGE, 0) \
	X("TLM_DIV", config_fw.tlm_div, UINT8, L_1, L_255, PC_RANGE, 0) \
	X("STUCK_N", config_fw.stuck_n, UINT16, L_0, L_60000, PC_RANGE, 0) \
	X("BAUD", config_fw.baud, UINT32, L_115200, L_1000000, PC_BAUD, PA_BAUD)

#define P_NAME(name, var, type, lo, hi, check, apply) name "\0"
#define P_DEF(name, var, type, lo, hi, check, apply) \
	{ (void *)&(var), lo, hi, MAV_PARAM_TYPE_##type, (check) | (apply) },

static const char param_names[] PROGMEM = PARAM_LIST(P_NAME);
static const struct param_def param_table[] PROGMEM = { PARAM_LIST(P_DEF) };

#define PARAM_N (sizeof param_table / sizeof param_table[0])
_Static_assert(PARAM_N == PARAM_COUNT, "param.h");

static int8_t param_list_next = -1;    /* next index a list request still owes, or -1 */

__attribute__((noinline)) static void param_def(uint8_t i, struct param_def *d)
{
	memcpy_P(d, &param_table[i], sizeof *d);
}

/* Parameter i's name (flash, NUL-terminated). */
__attribute__((noinline)) static const char *param_name(uint8_t i)
{
	const char *n = param_names;
	while (i--)
		while (pgm_read_byte(n++))
			;
	return n;
}

uint8_t param_count(void)
{
	return PARAM_N;
}

uint16_t param_layout(void)
{
	uint16_t crc = 0xFFFF;
	const char *n = param_names;
	for (uint8_t i = 0; i < PARAM_N; i++) {
		/* the name zero-padded to 13 bytes, then the type */
		uint8_t c = 1;
		for (uint8_t k = 0; k < PARAM_NAME_LEN; k++) {
			if (c)
				c = pgm_read_byte(n++);
			crc = store_crc16(crc, c);
		}
		crc = store_crc16(crc, pgm_read_byte(&param_table[i].type));
	}
	return crc;
}

static float param_read(const struct param_def *d)
{
	switch (d->type) {
	case MAV_PARAM_TYPE_UINT8:
		return *(uint8_t *)d->var;
	case MAV_PARAM_TYPE_INT16:
		return *(int16_t *)d->var;
	case MAV_PARAM_TYPE_UINT16:
		return *(uint16_t *)d->var;
	case MAV_PARAM_TYPE_UINT32:
		return *(uint32_t *)d->var;
	default:
		return *(float *)d->var;
	}
}

float param_get(uint8_t i)
{
	struct param_def d;
	param_def(i, &d);
	return param_read(&d);
}

static const char param_why_nan[] PROGMEM = "not a number";
static const char param_why_int[] PROGMEM = "not an integer";
static const char param_why_range[] PROGMEM = "out of range";
static const char param_why_rate[] PROGMEM = "not 100/200/250/500/1000";
static const char param_why_acc[] PROGMEM = "not 2/4/8/16 g";
static const char param_why_gyr[] PROGMEM = "not 250/500/1000/2000 dps";
static const char param_why_baud[] PROGMEM = "not 115200/1000000";

/* The sets of PC_RATE, PC_ACC_FS, PC_GYR_FS, each ended by 0, and why a value is not in them. */
static const uint16_t param_sets[] PROGMEM = {
	100, 200, 250, 500, 1000, 0,
	2, 4, 8, 16, 0,
	250, 500, 1000, 2000, 0,
};
static const uint8_t param_set_at[] PROGMEM = { 0, 6, 11 };
static const char *const param_why_set[] PROGMEM = {
	param_why_rate, param_why_acc, param_why_gyr, param_why_baud,
};

static const char *param_check_def(const struct param_def *d, float v)
{
	if (v != v)
		return param_why_nan;
	if (v < pgm_read_float(&param_limits[d->lo]) || v > pgm_read_float(&param_limits[d->hi]))
		return param_why_range;
	if (d->type == MAV_PARAM_TYPE_REAL32)
		return NULL;
	int32_t n = (int32_t)v;
	if (v != (float)n)
		return param_why_int;
	uint8_t c = d->how >> 4;
	if (!c)
		return NULL;
	if (c == PC_BAUD >> 4) {
		if (uart_baud_valid((uint32_t)n))
			return NULL;
	} else {
		/* in range, so n is at most 2000 */
		for (const uint16_t *p = param_sets + pgm_read_byte(&param_set_at[c - 1]);; p++) {
			uint16_t w = pgm_read_word(p);
			if (!w)
				break;
			if (w == (uint16_t)n)
				return NULL;
		}
	}
	return (const char *)pgm_read_word(&param_why_set[c - 1]);
}

const char *param_check(uint8_t i, float v)
{
	struct param_def d;
	param_def(i, &d);
	return param_check_def(&d, v);
}

static void param_write(const struct param_def *d, float v)
{
	switch (d->type) {
	case MAV_PARAM_TYPE_UINT8:
		*(uint8_t *)d->var = (uint8_t)v;
		break;
	case MAV_PARAM_TYPE_INT16:
		*(int16_t *)d->var = (int16_t)v;
		break;
	case MAV_PARAM_TYPE_UINT16:
		*(uint16_t *)d->var = (uint16_t)v;
		break;
	case MAV_PARAM_TYPE_UINT32:
		*(uint32_t *)d->var = (uint32_t)v;
		break;
	default:
		*(float *)d->var = v;
	}
}

void param_store_value(uint8_t i, float v)
{
	struct param_def d;
	param_def(i, &d);
	param_write(&d, v);
}

__attribute__((noinline))
void param_apply_all(void)
{
	sensor_configure();
	sample_restart();
}

static void param_send(uint8_t i)
{
	struct param_def d;
	mavlink_param_value_t p;
	param_def(i, &d);
	const char *n = param_name(i);
	for (uint8_t k = 0; k < sizeof p.param_id; k++) {   /* zero-padded */
		char c = (char)pgm_read_byte(n);
		p.param_id[k] = c;
		if (c)
			n++;
	}
	p.param_value = param_read(&d);
	p.param_type = d.type;
	p.param_count = PARAM_N;
	p.param_index = i;
	MAV_SEND(PARAM_VALUE, &p);
}

static int8_t param_find(const char *id)
{
	const char *n = param_names;
	for (uint8_t i = 0; i < PARAM_N; i++) {
		if (!strncmp_P(id, n, 16))   /* a param_id has 16 bytes */
			return (int8_t)i;
		while (pgm_read_byte(n++))
			;
	}
	return -1;
}

void param_on_request_list(void)
{
	param_list_next = 0;
}

void param_poll(void)
{
	if (param_list_next < 0 || !MAV_ROOM_BESIDE_RECORD(PARAM_VALUE))
		return;
	param_send((uint8_t)param_list_next);
	if (++param_list_next == PARAM_N)
		param_list_next = -1;
}

void param_on_request_read(const char *id, int16_t index)
{
	if (index < 0)
		index = param_find(id);
	/* no such parameter: no answer, as the parameter protocol has it */
	if (index >= 0 && index < (int16_t)PARAM_N)
		param_send((uint8_t)index);
}

__attribute__((noinline))
FLASH_LEAN void param_on_set(const char *id, float value)
{
	int8_t i = param_find(id);
	struct param_def d;
	if (i < 0) {
		mav_statustext_P(MAV_SEVERITY_WARNING, PSTR("PARAM_SET: no parameter %s"), id);
		return;
	}
	param_def((uint8_t)i, &d);
	const char *why = param_check_def(&d, value);
	if (!why && (d.how & (PA_CHIP | PA_CORE)) && cal_running())
		why = PSTR("calibration running");
	if (why) {
		mav_statustext_P(MAV_SEVERITY_WARNING, PSTR("%S refused: %S"), param_name((uint8_t)i),
				 why);
		param_send((uint8_t)i);   /* the unchanged value */
		return;
	}
	param_write(&d, value);
	if (d.how & PA_CHIP)
		sensor_configure();
	if (d.how & PA_CORE)
		sample_restart();
	param_send((uint8_t)i);
	if (d.how & PA_BAUD) {
		/* The reply goes out at the old rate; the host follows once it has it. */
		while (!uart_tx_idle())
			;
		uart_init(config_fw.baud);
	}
}
