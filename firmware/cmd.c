#include "cmd.h"

#include "boot.h"
#include "cal.h"
#include "config.h"
#include "flash.h"
#include "param.h"
#include "sample.h"
#include "sensor.h"
#include "store.h"

static uint8_t cmd_store_sys, cmd_store_comp;

/* A command parameter as an integer: its value if it is a whole number in 0..65534, else
 * 0xFFFF (no command takes that value): one float comparison path for all of them. */
__attribute__((noinline)) static uint16_t cmd_uint(float v)
{
	int32_t i = (int32_t)v;
	return i >= 0 && i < 0xFFFF && (float)i == v ? (uint16_t)i : 0xFFFF;
}

/* Does a calibration request name a sensor other than the gyro (param1) and the accelerometer
 * (param5)? The unit has no other (the command's definition: one sensor a request, the others
 * 0), so those are MAV_RESULT_UNSUPPORTED, not a cancel. A float is zero when its bits but the
 * sign are. */
static bool cmd_other_sensors(const mavlink_command_long_t *m)
{
	const uint32_t *p = (const uint32_t *)&m->param1;
	for (uint8_t i = 1; i < 7; i++)
		if (i != 4 && p[i] << 1)
			return true;
	return false;
}

/* The result for COMMAND_ACK, MAV_RESULT_IN_PROGRESS once a save or erase has started. */
static uint8_t cmd_storage(uint16_t action, uint8_t sys, uint8_t comp)
{
	/* param1, PREFLIGHT_STORAGE_PARAMETER_ACTION: 1 write, 2 reset to defaults; 0, read
	 * back what is stored, has no user (the record loads at boot), and is DENIED. */
	if (store_busy() || cal_running())
		return MAV_RESULT_TEMPORARILY_REJECTED;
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

FLASH_LEAN __attribute__((noinline))
void cmd_on_long(const mavlink_command_long_t *m, uint8_t sys, uint8_t comp)
{
	uint8_t result = MAV_RESULT_ACCEPTED;
	uint16_t p1 = cmd_uint(m->param1);
	uint16_t cmd = m->command;
	switch (cmd) {
	case MAV_CMD_PREFLIGHT_CALIBRATION: {
		uint16_t p5 = cmd_uint(m->param5);
		if (cmd_other_sensors(m)) {
			result = MAV_RESULT_UNSUPPORTED;   /* no magnetometer, barometer, radio, ESC */
		} else if (p1 == 0 && p5 == 0) {
			/* All zero: cancel, as ground stations send it. */
			cal_cancel();
		} else if (p1 != 1 && p5 != 1) {
			result = MAV_RESULT_UNSUPPORTED;   /* only gyro (p1) / accel (p5) = 1 */
		} else if (sample_source() == RIG_SOURCE_SENSOR &&
			   sensor_fault() != SENSOR_FAULT_NONE) {
			result = MAV_RESULT_FAILED;   /* the fault was said ("MPU6050 fault: ...") */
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
	case MAV_CMD_RIG_STREAM:
		if (p1 > 1)
			result = MAV_RESULT_DENIED;
		else
			sample_stream(p1);
		break;
	case MAV_CMD_REQUEST_MESSAGE: {
		void (*send)(void) = p1 == MAVLINK_MSG_ID_RIG_BOOT_INFO ? boot_send_info :
				     p1 == MAVLINK_MSG_ID_AUTOPILOT_VERSION ? boot_send_version :
				     p1 == MAVLINK_MSG_ID_SYS_STATUS ? sample_send_sys_status :
				     p1 == MAVLINK_MSG_ID_RIG_TIMING ? sample_request_timing : NULL;
		if (!send) {
			result = MAV_RESULT_UNSUPPORTED;
			break;
		}
		mav_command_ack(cmd, result, 0, sys, comp);
		send();   /* the message after its ACK (RIG_TIMING once the loop has room) */
		return;
	}
	default:
		result = MAV_RESULT_UNSUPPORTED;
	}
	mav_command_ack(cmd, result, 0, sys, comp);
	if (result == MAV_RESULT_ACCEPTED && cmd == MAV_CMD_PREFLIGHT_REBOOT_SHUTDOWN)
		boot_reboot();
}
