/* rig firmware: MPU6050 -> estimation core -> MAVLink, on an ATmega328P at 16 MHz.
 * One loop: serve the sensor first, then the telemetry, then the link; sleep whenever nothing
 * is pending so that an emulator runs as fast as the firmware is lean. */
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

/* HEARTBEAT due every 244 Timer1 ticks (0.9994 s): the tick turn looks every tick, and the
 * loop never stalls for the 256 that would wrap the difference (the watchdog bites after
 * 500 ms). */
#define MAIN_HB_TICKS 244
static uint8_t main_hb_tick;   /* clock_tick of the last HEARTBEAT */
static uint8_t main_tick;   /* clock_tick at the last periodic check */

static void main_periodic(void)
{
	if ((uint8_t)(clock_tick - main_hb_tick) >= MAIN_HB_TICKS) {
		main_hb_tick += MAIN_HB_TICKS;
		sample_heartbeat();
	}
	stack_poll();
	mav_tick();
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
		/* Then the telemetry (sample_telemetry), the link and the rest, bounded each turn:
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
		}
		if (sent || sensor_pending_work() || sample_injection_due() || uart_rx_ready())
			continue;
		clock_wait_events();
	}
}
