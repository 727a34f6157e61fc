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

static void cmd_storage(const mavlink_command_long_t *m, uint8_t sys, uint8_t comp)
{
	/* param1, PREFLIGHT_STORAGE_PARAMETER_ACTION: 0 read, 1 write, 2 reset to defaults. */
	uint8_t action = (uint8_t)m->param1;
	if (store_busy() || cal_running()) {
		mav_command_ack(m->command, MAV_RESULT_TEMPORARILY_REJECTED, 0, sys, comp);
		return;
	}
	switch (action) {
	case 0: {
		enum store_state st = store_load();
		if (st == STORE_LOADED) {
			param_apply_all();
			sensor_write_offsets();
		} else {
			mav_statustext_P(MAV_SEVERITY_WARNING, PSTR("EEPROM: %S"),
					 st == STORE_NONE ? PSTR("no record") :
					 st == STORE_CORRUPT ? PSTR("corrupt record ignored") :
					 PSTR("old layout ignored"));
		}
		mav_command_ack(m->command, st == STORE_LOADED ? MAV_RESULT_ACCEPTED : MAV_RESULT_FAILED,
				0, sys, comp);
		return;
	}
	case 1:
	case 2:
		if (action == 1) {
			store_save();
		} else {
			/* Defaults, and the chip's own offsets back in the registers. */
			uint32_t baud = config_fw.baud;
			config_default();
			config_fw.baud = baud;   /* the link keeps working */
			sensor_factory_offsets();
			param_apply_all();
			store_erase();
		}
		cmd_store_sys = sys;
		cmd_store_comp = comp;
		mav_command_ack(m->command, MAV_RESULT_IN_PROGRESS, 0, sys, comp);
		return;
	default:
		mav_command_ack(m->command, MAV_RESULT_DENIED, 0, sys, comp);
	}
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
	switch (m->command) {
	case MAV_CMD_PREFLIGHT_CALIBRATION:
		if (m->param1 == 0 && m->param5 == 0) {
			/* All zero: cancel, as ground stations send it. */
			cal_cancel();
		} else if (m->param1 != 1 && m->param5 != 1) {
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
	case MAV_CMD_PREFLIGHT_STORAGE:
		cmd_storage(m, sys, comp);
		return;
	case MAV_CMD_PREFLIGHT_REBOOT_SHUTDOWN:
		if (m->param1 != 1) {
			result = MAV_RESULT_UNSUPPORTED;   /* reboot only: no shutdown, no bootloader */
			break;
		}
		mav_command_ack(m->command, MAV_RESULT_ACCEPTED, 0, sys, comp);
		boot_reboot();
	case MAV_CMD_RIG_SET_SOURCE:
		if (m->param1 != RIG_SOURCE_SENSOR && m->param1 != RIG_SOURCE_INJECTION) {
			result = MAV_RESULT_DENIED;
		} else if (cal_running()) {
			result = MAV_RESULT_TEMPORARILY_REJECTED;
		} else {
			sample_set_source((uint8_t)m->param1);
		}
		break;
	case MAV_CMD_RIG_ZERO_POSITION:
		sample_zero_position();
		break;
	case MAV_CMD_RIG_STREAM:
		if (m->param1 != 0 && m->param1 != 1)
			result = MAV_RESULT_DENIED;
		else
			sample_stream(m->param1 == 1);
		break;
	case CMD_REQUEST_MESSAGE:
		if (m->param1 == MAVLINK_MSG_ID_RIG_TIMING) {
			sample_request_timing();
		} else if (m->param1 == MAVLINK_MSG_ID_RIG_BOOT_INFO) {
			mav_command_ack(m->command, MAV_RESULT_ACCEPTED, 0, sys, comp);
			boot_send_info();
			return;
		} else {
			result = MAV_RESULT_UNSUPPORTED;
		}
		break;
	default:
		result = MAV_RESULT_UNSUPPORTED;
	}
	mav_command_ack(m->command, result, 0, sys, comp);
}
