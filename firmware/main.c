/* rig firmware: MPU6050 -> estimation core -> MAVLink, on an ATmega328P at 16 MHz.
 * One loop: serve the sensor first, then the link, then the slow periodic messages; sleep
 * whenever nothing is pending so that an emulator runs as fast as the firmware is lean. */
#include "board.h"
#include "boot.h"
#include "cal.h"
#include "clock.h"
#include "cmd.h"
#include "config.h"
#include "mav.h"
#include "param.h"
#include "sample.h"
#include "sensor.h"
#include "stack.h"
#include "store.h"
#include "uart.h"

#include <avr/interrupt.h>
#include <avr/wdt.h>

/* HEARTBEAT every 244 Timer1 ticks (0.9994 s); the loop never stalls for the 256 ticks that
 * would wrap the difference (the watchdog bites after 500 ms). */
#define MAIN_HB_TICKS 244
static uint8_t main_hb_tick;   /* clock_tick of the last HEARTBEAT */
static uint8_t main_tick;   /* clock_tick at the last periodic check */

static void main_periodic(void)
{
	/* once the TX ring has room for it and a record (else a tick later): waiting in the
	 * send, the loop would leave the next sample unread; and as a longer piece of work, so
	 * that it never follows another into a sample */
	if ((uint8_t)(clock_tick - main_hb_tick) >= MAIN_HB_TICKS && sample_piece_free() &&
	    MAV_ROOM_BESIDE_RECORD(HEARTBEAT)) {
		main_hb_tick += MAIN_HB_TICKS;
		sample_piece_take();
		bool bad = sample_source() == RIG_SOURCE_SENSOR && sensor_fault() != SENSOR_FAULT_NONE;
		mav_heartbeat(bad ? MAV_STATE_CRITICAL : MAV_STATE_ACTIVE);
	}
	stack_poll();
	mav_tick();
}

static const char main_txt_drops[] PROGMEM = "telemetry behind: %u frames dropped";
static const char main_txt_skipped[] PROGMEM = "GCS messages skipped: %u";
static const char main_txt_pauses[] PROGMEM = "link noise: receiver paused %u times";
static const char *const main_reports[] PROGMEM = {
	main_txt_drops, main_txt_skipped, main_txt_pauses,
};

/* The slow messages: a longer piece of work each (sample_piece_free), so that they leave the
 * TX ring room for the next record, and none of them delays a sample by much. */
static void main_slow(void)
{
	/* after a RIG_TIMING: 1 the drops, 2 the GCS messages skipped, 3 the receiver's pauses */
	static uint8_t report;
	if (!sample_piece_free())
		return;
	if (sample_poll_timing()) {
		report = 1;
		sample_piece_take();
	} else if (report && mav_room(MAVLINK_MSG_ID_STATUSTEXT_LEN)) {
		uint16_t n = report == 1 ? mav_take_drops() :
			     report == 2 ? sample_take_gcs_skipped() : mav_take_rx_pauses();
		if (n) {
			mav_statustext_P(MAV_SEVERITY_WARNING,
					 (const char *)pgm_read_word(&main_reports[report - 1]), n);
			sample_piece_take();
		}
		report = report == 3 ? 0 : report + 1;
	}
}

/* The loop calls the handlers, and main the boot-time functions, out of line (noinline in
 * their files): inlined, their locals would live in main's frame, under every other call,
 * in 2 KB of SRAM. */
int main(void)
{
	BOARD_DBG_DDR |= _BV(BOARD_DBG_BIT);
	clock_init();
	config_default();
	boot_eeprom_state = store_load();
	boot_count = store_count_boot();
	uart_init(config_fw.baud);
	sei();
	sensor_init(boot_eeprom_state == STORE_LOADED);
	sample_restart();
	sensor_listen(true);
	boot_stack_free = stack_free();
	boot_send_info();
	main_hb_tick = clock_tick - MAIN_HB_TICKS;   /* the first one at once */
	wdt_enable(WDTO_500MS);

	struct mpu_sample s;   /* the bus reads into it: one object for the whole loop */
	struct sample_in in;
	for (;;) {
		bool got = false;
		wdt_reset();
		if (sensor_poll(&s, &in)) {
			in.index = sample_count();
			got = true;
		} else if (sample_injection_due() && sample_injected(&s, &in)) {
			got = true;
		}
		if (got) {   /* the samples first */
			sample_process(&s, in.t_drdy, in.t_read, in.index, in.flags);
			continue;
		}
		/* Then one frame of telemetry, the link and the rest, a bounded piece each per turn:
		 * a handler that needs the bus waits for a read in flight (sensor.c), and a loop
		 * short of CPU still serves the link. */
		bool sent = sample_telemetry();
		if (uart_rx_ready())   /* the test here: mav_poll() saves its registers on entry */
			mav_poll();
		cal_poll();
		cmd_poll();
		param_poll();
		sensor_report();
		/* Once per Timer1 tick (4 ms), whether the loop sleeps or is overloaded. */
		if (main_tick != clock_tick) {
			main_tick = clock_tick;
			main_periodic();
		} else if (!sent && !sensor_read_ending()) {   /* a turn of its own, not into a sample */
			main_slow();
		}
		if (sent || sensor_pending_work() || sample_injection_due() || uart_rx_ready())
			continue;
		clock_wait_events();
	}
}
