#include "boot.h"

#include "clock.h"
#include "config.h"
#include "mav.h"
#include "sensor.h"
#include "uart.h"

#include <avr/interrupt.h>
#include <avr/wdt.h>
#include <stddef.h>
#include <string.h>

uint8_t boot_reset_cause __attribute__((section(".noinit")));
uint16_t boot_count;
uint8_t boot_eeprom_state;
uint16_t boot_stack_free;

/* Before anything else: a watchdog reset leaves the watchdog running at 15 ms, so it must go
 * off here. Optiboot clears MCUSR itself and passes the old value in r2. */
void boot_early(void) __attribute__((naked, used, section(".init3")));
void boot_early(void)
{
	uint8_t cause = MCUSR, r2;
	__asm__ volatile("mov %0, r2" : "=r"(r2));
	MCUSR = 0;
	wdt_disable();
	boot_reset_cause = cause ? cause : r2;
}

__attribute__((noinline))
void boot_send_info(void)
{
	mavlink_rig_boot_info_t p = {
		.fw_hash = RIG_FW_HASH,
		.dialect_hash = RIG_DIALECT_HASH,
		.boot_count = boot_count,
		.rate_hz = config_ins.rate_hz,
		.stack_free = boot_stack_free,
		.reset_cause = boot_reset_cause,
		.who_am_i = sensor_who_am_i(),
		.eeprom_state = boot_eeprom_state,
	};
	MAV_SEND(RIG_BOOT_INFO, &p);
}

/* AUTOPILOT_VERSION up to flight_custom_version, which holds the build hash (the rest is zero:
 * no version numbers, ids or uid); capabilities: MAVLink 2, and integer parameters cast to
 * the float of PARAM_VALUE (param.c), as ArduPilot does, not copied bytewise. No FTP. */
#define BOOT_CAPABILITIES (MAV_PROTOCOL_CAPABILITY_MAVLINK2 | MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_C_CAST)
__attribute__((noinline))
void boot_send_version(void)
{
	uint8_t p[offsetof(mavlink_autopilot_version_t, flight_custom_version) + 4];
	_Static_assert(offsetof(mavlink_autopilot_version_t, capabilities) == 0 &&
		       BOOT_CAPABILITIES >> 8 < 1ul << 16, "capabilities in bytes 1 and 2");
	memset(p, 0, sizeof p - 4);
	p[1] = (uint8_t)(BOOT_CAPABILITIES >> 8);
	p[2] = (uint8_t)(BOOT_CAPABILITIES >> 16);
	uint32_t hash = RIG_FW_HASH;
	memcpy(p + sizeof p - 4, &hash, 4);
	mav_send(MAVLINK_MSG_ID_AUTOPILOT_VERSION, p,
		 sizeof p | (uint16_t)MAVLINK_MSG_ID_AUTOPILOT_VERSION_CRC << 8);
}

void boot_reboot(void)
{
	/* the last frames out first (the ACK): 160 bytes take 14 ms at 115200 baud; bounded at
	 * 16-20 ms, so a TXC that never comes (simavr 1.6 does not raise it, measured) costs no
	 * more */
	for (uint8_t t = clock_tick; !uart_tx_idle() && (uint8_t)(clock_tick - t) < 5;)
		;
	cli();
	wdt_enable(WDTO_15MS);
	for (;;)
		;
}
