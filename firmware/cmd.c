#include "cmd.h"

#include "boot.h"
#include "cal.h"
#include "config.h"
#include "param.h"
#include "sample.h"
#include "sensor.h"
#include "store.h"

/* MAV_CMD_REQUEST_MESSAGE of common.xml: the dialect does not carry common's MAV_CMD list. */
#define CMD_REQUEST_MESSAGE 512

static uint8_t cmd_store_sys, cmd_store_comp;

/* A command parameter as an integer: its value if it is a whole number in 0..65534, else
 * 0xFFFF (no command takes that value): one float comparison path for all of them. */
__attribute__((noinline)) static uint16_t cmd_uint(float v)
{
	int32_t i = (int32_t)v;
	return i >= 0 && i < 0xFFFF && (float)i == v ? (uint16_t)i : 0xFFFF;
}

/* The result for COMMAND_ACK, MAV_RESULT_IN_PROGRESS once a save or erase has started. */
static uint8_t cmd_storage(uint16_t action, uint8_t sys, uint8_t comp)
{
	/* param1, PREFLIGHT_STORAGE_PARAMETER_ACTION: 0 read, 1 write, 2 reset to defaults. */
	if (store_busy() || cal_running())
		return MAV_RESULT_TEMPORARILY_REJECTED;
	if (action == 0) {
		uint8_t st = store_load();
		if (st == STORE_LOADED) {
			param_apply_all();
			sensor_write_offsets();
			return MAV_RESULT_ACCEPTED;
		}
		mav_statustext_P(MAV_SEVERITY_WARNING, PSTR("EEPROM: %S"),
				 st == STORE_NONE ? PSTR("no record") :
				 st == STORE_CORRUPT ? PSTR("corrupt record ignored") :
				 PSTR("old layout ignored"));
		return MAV_RESULT_FAILED;
	}
	if (action == 1) {
		store_save();
	} else if (action == 2) {
		/* Defaults, and the chip's own offsets back in the registers. */
		uint32_t baud = config_fw.baud;
		config_default();
		config_fw.baud = baud;   /* the link keeps working */
		sensor_factory_offsets();
		param_apply_all();
		store_erase();
	} else {
		return MAV_RESULT_DENIED;
	}
	cmd_store_sys = sys;
	cmd_store_comp = comp;
	return MAV_RESULT_IN_PROGRESS;
}

void cmd_poll(void)
{
	if (store_poll())
		mav_command_ack(MAV_CMD_PREFLIGHT_STORAGE, MAV_RESULT_ACCEPTED, 100, cmd_store_sys,
				cmd_store_comp);
}

__attribute__((noinline))
void cmd_on_long(const mavlink_command_long_t *m, uint8_t sys, uint8_t comp)
{
	uint8_t result = MAV_RESULT_ACCEPTED;
	uint16_t p1 = cmd_uint(m->param1);
	uint16_t cmd = m->command;
	switch (cmd) {
	case MAV_CMD_PREFLIGHT_CALIBRATION: {
		uint16_t p5 = cmd_uint(m->param5);
		if (p1 == 0 && p5 == 0) {
			/* All zero: cancel, as ground stations send it. */
			cal_cancel();
		} else if (p1 != 1 && p5 != 1) {
			result = MAV_RESULT_UNSUPPORTED;   /* only gyro (p1) / accel (p5) = 1 */
		} else if (sample_source() == RIG_SOURCE_SENSOR &&
			   sensor_fault() != SENSOR_FAULT_NONE) {
			result = MAV_RESULT_FAILED;
			mav_statustext_P(MAV_SEVERITY_ERROR, PSTR("calibration refused: sensor fault"));
		} else if (!cal_start(sys, comp)) {
			result = MAV_RESULT_IN_PROGRESS;   /* already running */
		} else {
			return;   /* cal_start acknowledged; cal_poll() sends the end */
		}
		break;
	}
	case MAV_CMD_PREFLIGHT_STORAGE:
		result = cmd_storage(p1, sys, comp);
		break;
	case MAV_CMD_PREFLIGHT_REBOOT_SHUTDOWN:
		/* reboot only: no shutdown, no bootloader */
		if (p1 != 1)
			result = MAV_RESULT_UNSUPPORTED;
		break;
	case MAV_CMD_RIG_SET_SOURCE:
		if (p1 > RIG_SOURCE_INJECTION)
			result = MAV_RESULT_DENIED;
		else if (cal_running())
			result = MAV_RESULT_TEMPORARILY_REJECTED;
		else
			sample_set_source((uint8_t)p1);
		break;
	case MAV_CMD_RIG_ZERO_POSITION:
		sample_zero_position();
		break;
	case MAV_CMD_RIG_STREAM:
		if (p1 > 1)
			result = MAV_RESULT_DENIED;
		else
			sample_stream(p1);
		break;
	case CMD_REQUEST_MESSAGE:
		if (p1 == MAVLINK_MSG_ID_RIG_TIMING)
			sample_request_timing();
		else if (p1 != MAVLINK_MSG_ID_RIG_BOOT_INFO)
			result = MAV_RESULT_UNSUPPORTED;
		break;
	default:
		result = MAV_RESULT_UNSUPPORTED;
	}
	mav_command_ack(cmd, result, 0, sys, comp);
	if (result == MAV_RESULT_ACCEPTED) {
		if (cmd == MAV_CMD_PREFLIGHT_REBOOT_SHUTDOWN)
			boot_reboot();
		if (cmd == CMD_REQUEST_MESSAGE && p1 == MAVLINK_MSG_ID_RIG_BOOT_INFO)
			boot_send_info();
	}
}
