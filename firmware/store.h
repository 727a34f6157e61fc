/* EEPROM: boot counter and one record of parameters + calibration, with a layout version and a
 * CRC. A record that fails either is reported and ignored, never applied. */
#ifndef STORE_H
#define STORE_H

#include <stdbool.h>
#include <stdint.h>

/* Values of RIG_BOOT_INFO.eeprom_state. */
enum store_state {
	STORE_LOADED = 0,
	STORE_NONE = 1,
	STORE_CORRUPT = 2,
	STORE_OLD = 3,
};

/* avr-libc's _crc16_update, one copy for the record and the parameter layout. */
uint16_t store_crc16(uint16_t crc, uint8_t b);

/* Count this boot; returns the boots since the EEPROM was erased, this one included. */
uint16_t store_count_boot(void);

/* Check the record and, only if it is whole and of this layout, apply it to the config. */
uint8_t store_load(void);

/* Write or invalidate the record in the background, one byte per store_poll(): the EEPROM
 * takes 3.4 ms a byte and the sample loop must keep running. */
void store_save(void);
void store_erase(void);
bool store_busy(void);
/* Advance a save/erase; true when one has just finished. */
bool store_poll(void);

#endif
