#include "store.h"

#include "config.h"
#include "flash.h"
#include "param.h"

#include <avr/eeprom.h>
#include <string.h>
#include <util/crc16.h>

#define STORE_BOOTS_ADDR   ((uint16_t *)0)
#define STORE_REC_ADDR     16
#define STORE_MAGIC0       'R'
#define STORE_MAGIC1       'G'
#define STORE_LAYOUT       2     /* bump when the body's format changes (2: clock_ppm) */

/* Record: magic[2], layout, table crc[2], body length[2], body, crc16[2] over all before it.
 * Body: every parameter as a float in table order, then the calibration result. */
#define STORE_HDR_LEN      7
#define STORE_BODY_LEN     (param_count() * 4u + sizeof(ins_cal_result_t))

__attribute__((noinline))
uint16_t store_crc16(uint16_t crc, uint8_t b)
{
	return _crc16_update(crc, b);
}

enum { STORE_IDLE, STORE_SAVING, STORE_ERASING };
static uint8_t store_job;
/* The whole record is shorter than 256 bytes: positions in it are bytes. */
_Static_assert(STORE_HDR_LEN + sizeof(float) * PARAM_COUNT + sizeof(ins_cal_result_t) + 2 < 256, "store_pos");
static uint8_t store_pos;
static uint16_t store_crc;

__attribute__((noinline))
uint16_t store_count_boot(void)
{
	uint16_t n = eeprom_read_word(STORE_BOOTS_ADDR);
	n = (n == 0xFFFF) ? 1 : n + 1;   /* erased EEPROM reads 0xFFFF */
	eeprom_update_word(STORE_BOOTS_ADDR, n);
	return n;
}

/* Byte i of the record as it would be written from the live configuration (crc excluded). */
FLASH_LEAN static uint8_t store_byte(uint8_t i)
{
	uint16_t layout = param_layout(), len = STORE_BODY_LEN;
	if (i < STORE_HDR_LEN) {
		const uint8_t hdr[STORE_HDR_LEN] = { STORE_MAGIC0, STORE_MAGIC1, STORE_LAYOUT,
						     (uint8_t)layout, (uint8_t)(layout >> 8),
						     (uint8_t)len, (uint8_t)(len >> 8) };
		return hdr[i];
	}
	i -= STORE_HDR_LEN;
	if (i < param_count() * 4u) {
		float v = param_get((uint8_t)(i / 4));
		return ((const uint8_t *)&v)[i % 4];
	}
	return ((const uint8_t *)&config_ins.cal)[i - param_count() * 4u];
}

__attribute__((noinline))
static uint8_t store_rd(uint16_t off)
{
	return eeprom_read_byte((const uint8_t *)(STORE_REC_ADDR + off));
}

__attribute__((noinline))
uint8_t store_load(void)
{
	uint16_t crc = 0xFFFF;
	if (store_rd(0) != STORE_MAGIC0 || store_rd(1) != STORE_MAGIC1)
		return STORE_NONE;
	/* The header says how long the body is, so the CRC can be checked whatever the layout. */
	uint16_t len = store_rd(5) | (uint16_t)store_rd(6) << 8;
	if (len > E2END - STORE_REC_ADDR - STORE_HDR_LEN - 2)
		return STORE_CORRUPT;
	for (uint16_t i = 0; i < STORE_HDR_LEN + len; i++)
		crc = store_crc16(crc, store_rd(i));
	if ((store_rd(STORE_HDR_LEN + len) | (uint16_t)store_rd(STORE_HDR_LEN + len + 1) << 8) != crc)
		return STORE_CORRUPT;
	for (uint8_t i = 0; i < STORE_HDR_LEN; i++)
		if (store_rd(i) != store_byte(i))
			return STORE_OLD;
	/* Whole and current. A value this table refuses means another firmware wrote it: check
	 * them all before applying any. */
	for (uint8_t pass = 0; pass < 2; pass++) {
		for (uint8_t p = 0; p < param_count(); p++) {
			float v;
			eeprom_read_block(&v, (const void *)(STORE_REC_ADDR + STORE_HDR_LEN + p * 4u),
					  sizeof v);
			if (!pass && param_check(p, v))
				return STORE_OLD;
			if (pass)
				param_store_value(p, v);
		}
	}
	eeprom_read_block(&config_ins.cal,
			  (const void *)(STORE_REC_ADDR + STORE_HDR_LEN + param_count() * 4u),
			  sizeof config_ins.cal);
	return STORE_LOADED;
}

void store_save(void)
{
	store_job = STORE_SAVING;
	store_pos = 0;
	store_crc = 0xFFFF;
}

void store_erase(void)
{
	store_job = STORE_ERASING;
	store_pos = 0;
}

bool store_busy(void)
{
	return store_job != STORE_IDLE;
}

bool store_poll(void)
{
	if (store_job == STORE_IDLE || !eeprom_is_ready())
		return false;
	uint8_t *dst = (uint8_t *)(STORE_REC_ADDR + store_pos);
	if (store_job == STORE_ERASING) {
		/* Breaking the magic is enough: the record then reads as absent. */
		eeprom_update_byte(dst, 0xFF);
		if (++store_pos < 2)
			return false;
	} else {
		uint16_t body_end = STORE_HDR_LEN + STORE_BODY_LEN;
		uint8_t b;
		/* The CRC covers the bytes as written, so a parameter changed mid-save still
		 * leaves a consistent record. */
		if (store_pos < body_end) {
			b = store_byte(store_pos);
			store_crc = store_crc16(store_crc, b);
		} else {
			b = store_pos == body_end ? (uint8_t)store_crc : (uint8_t)(store_crc >> 8);
		}
		eeprom_update_byte(dst, b);
		if (++store_pos < body_end + 2)
			return false;
	}
	store_job = STORE_IDLE;
	return true;
}
