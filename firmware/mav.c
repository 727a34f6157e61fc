#include "mav.h"

#include "cmd.h"
#include "param.h"
#include "sample.h"

#include <avr/pgmspace.h>
#include <stdarg.h>
#include <string.h>

_Static_assert(MAVLINK_MSG_ID_COMMAND_LONG_LEN <= MAVLINK_MAX_PAYLOAD_LEN, "rx buffer too small");

/* CRC extra and lengths of the messages the firmware accepts; anything else fails its CRC
 * and is dropped by the parser. In flash: the generated table would take ~130 B of SRAM. */
#define MAV_RX(NAME) { MAVLINK_MSG_ID_##NAME, MAVLINK_MSG_ID_##NAME##_CRC, \
		       MAVLINK_MSG_ID_##NAME##_MIN_LEN, MAVLINK_MSG_ID_##NAME##_LEN, 0, 0, 0 }
static const mavlink_msg_entry_t mav_rx_table[] PROGMEM = {
	MAV_RX(PARAM_REQUEST_READ),
	MAV_RX(PARAM_REQUEST_LIST),
	MAV_RX(PARAM_SET),
	MAV_RX(COMMAND_LONG),
	MAV_RX(RIG_INJECT),
};

const mavlink_msg_entry_t *mavlink_get_msg_entry(uint32_t msgid)
{
	static mavlink_msg_entry_t e;
	for (uint8_t i = 0; i < sizeof mav_rx_table / sizeof mav_rx_table[0]; i++) {
		memcpy_P(&e, &mav_rx_table[i], sizeof e);
		if (e.msgid == msgid)
			return &e;
	}
	return NULL;
}

static mavlink_message_t mav_rx;
static uint16_t mav_drops;

static bool mav_for_us(uint8_t sys, uint8_t comp)
{
	return (sys == 0 || sys == BOARD_SYSID) && (comp == 0 || comp == BOARD_COMPID);
}

static void mav_dispatch(const mavlink_message_t *m)
{
	switch (m->msgid) {
	case MAVLINK_MSG_ID_RIG_INJECT: {
		mavlink_rig_inject_t p;
		mavlink_msg_rig_inject_decode(m, &p);
		sample_on_inject(&p);
		break;
	}
	case MAVLINK_MSG_ID_PARAM_REQUEST_LIST: {
		mavlink_param_request_list_t p;
		mavlink_msg_param_request_list_decode(m, &p);
		if (mav_for_us(p.target_system, p.target_component))
			param_on_request_list();
		break;
	}
	case MAVLINK_MSG_ID_PARAM_REQUEST_READ: {
		mavlink_param_request_read_t p;
		mavlink_msg_param_request_read_decode(m, &p);
		if (mav_for_us(p.target_system, p.target_component))
			param_on_request_read(p.param_id, p.param_index);
		break;
	}
	case MAVLINK_MSG_ID_PARAM_SET: {
		mavlink_param_set_t p;
		mavlink_msg_param_set_decode(m, &p);
		if (mav_for_us(p.target_system, p.target_component))
			param_on_set(p.param_id, p.param_value);
		break;
	}
	case MAVLINK_MSG_ID_COMMAND_LONG: {
		mavlink_command_long_t p;
		mavlink_msg_command_long_decode(m, &p);
		if (mav_for_us(p.target_system, p.target_component))
			cmd_on_long(&p, m->sysid, m->compid);
		break;
	}
	}
}

void mav_poll(void)
{
	int16_t c;
	/* One message per call: the caller gets to serve a data-ready between messages. */
	while ((c = uart_read()) >= 0) {
		/* The channel status is shared with the sender: it only uses the TX sequence. */
		if (mavlink_frame_char_buffer(&mav_rx, mavlink_get_channel_status(MAVLINK_COMM_0),
					      (uint8_t)c, NULL, NULL) ==
		    MAVLINK_FRAMING_OK) {
			mav_dispatch(&mav_rx);
			return;
		}
	}
}

/* The generated finalize routine, leaner: MAVLink 2 only, no signing, CRC in avr-libc's
 * assembly, bytes straight into the TX ring. It took ~4,000 cycles for a RIG_SAMPLE. */
static uint8_t mav_tx_seq;

/* CRC-16/MCRF4XX over a buffer: avr-libc's _crc_ccitt_update body in the loop (the compiler
 * calls that inline function out of line: 38 cycles a byte instead of 21). */
static uint16_t mav_crc(uint16_t crc, const uint8_t *p, uint8_t n)
{
	while (n--) {
		uint8_t d = *p++;
		__asm__("eor %A0,%1\n\t"
			"mov __tmp_reg__,%A0\n\t"
			"swap %A0\n\t"
			"andi %A0,0xf0\n\t"
			"eor %A0,__tmp_reg__\n\t"
			"mov __tmp_reg__,%B0\n\t"
			"mov %B0,%A0\n\t"
			"swap %A0\n\t"
			"andi %A0,0x0f\n\t"
			"eor __tmp_reg__,%A0\n\t"
			"lsr %A0\n\t"
			"eor %B0,%A0\n\t"
			"eor %A0,%B0\n\t"
			"lsl %A0\n\t"
			"lsl %A0\n\t"
			"lsl %A0\n\t"
			"eor %A0,__tmp_reg__"
			: "+d"(crc)
			: "r"(d)
			: "r0");
	}
	return crc;
}

void mav_send(uint32_t msgid, const void *payload, uint8_t min_len, uint8_t len, uint8_t crc_extra)
{
	const uint8_t *p = payload;
	(void)min_len;   /* MAVLink 1 only */
	while (len > 1 && p[len - 1] == 0)   /* MAVLink 2 trims trailing zeros */
		len--;
	uint8_t hdr[MAVLINK_NUM_HEADER_BYTES] = {
		MAVLINK_STX, len, 0, 0, mav_tx_seq++, BOARD_SYSID, BOARD_COMPID,
		(uint8_t)msgid, (uint8_t)(msgid >> 8), (uint8_t)(msgid >> 16),
	};
	uint16_t crc = mav_crc(0xFFFF, hdr + 1, sizeof hdr - 1);
	crc = mav_crc(crc, p, len);
	crc = mav_crc(crc, &crc_extra, 1);
	uint8_t ck[2] = { (uint8_t)crc, (uint8_t)(crc >> 8) };
	uart_write(hdr, sizeof hdr);
	uart_write(p, len);
	uart_write(ck, sizeof ck);
}

bool mav_room(uint8_t payload_len)
{
	return uart_tx_free() >= payload_len + MAVLINK_NUM_NON_PAYLOAD_BYTES;
}

void mav_count_drop(void)
{
	mav_drops++;
}

uint16_t mav_take_drops(void)
{
	uint16_t n = mav_drops;
	mav_drops = 0;
	return n;
}

void mav_heartbeat(uint8_t system_status)
{
	mavlink_heartbeat_t p = {
		.custom_mode = 0,
		.type = MAV_TYPE_GENERIC,
		.autopilot = MAV_AUTOPILOT_GENERIC,
		.base_mode = 0,
		.system_status = system_status,
		.mavlink_version = MAVLINK_VERSION,
	};
	MAV_SEND(HEARTBEAT, &p);
}

/* A small printf for STATUSTEXT (avr-libc's vfprintf costs 1.4 KB of flash): %S flash string,
 * %s RAM string of at most 16 characters (a param_id need not be terminated), %u / %d 16-bit
 * integers, %x one byte as two hex digits. Output stops at the field's 50 characters. */
static char *mav_put(char *o, char *end, char c)
{
	if (o < end)
		*o++ = c;
	return o;
}

static char *mav_put_uint(char *o, char *end, uint16_t v)
{
	char d[5];
	uint8_t n = 0;
	do {
		d[n++] = (char)('0' + v % 10);
		v /= 10;
	} while (v);
	while (n)
		o = mav_put(o, end, d[--n]);
	return o;
}

__attribute__((noinline)) void mav_statustext_P(uint8_t severity, const char *fmt_P, ...)
{
	mavlink_statustext_t p;
	char *o = p.text, *end = p.text + sizeof p.text;
	va_list ap;
	memset(&p, 0, sizeof p);
	p.severity = severity;
	va_start(ap, fmt_P);
	for (char c; (c = (char)pgm_read_byte(fmt_P++));) {
		if (c != '%') {
			o = mav_put(o, end, c);
			continue;
		}
		c = (char)pgm_read_byte(fmt_P++);
		if (c == 'S') {
			for (const char *t = va_arg(ap, const char *); (c = (char)pgm_read_byte(t++));)
				o = mav_put(o, end, c);
		} else if (c == 's') {
			const char *t = va_arg(ap, const char *);
			for (uint8_t i = 0; i < 16 && t[i]; i++)
				o = mav_put(o, end, t[i]);
		} else if (c == 'x') {
			uint8_t v = (uint8_t)va_arg(ap, int);
			for (uint8_t sh = 8; sh;) {
				sh -= 4;
				uint8_t d = (v >> sh) & 15;
				o = mav_put(o, end, (char)(d < 10 ? '0' + d : 'A' + d - 10));
			}
		} else if (c == 'd') {
			int16_t v = (int16_t)va_arg(ap, int);
			if (v < 0)
				o = mav_put(o, end, '-');
			o = mav_put_uint(o, end, v < 0 ? (uint16_t)-v : (uint16_t)v);
		} else {   /* 'u' */
			o = mav_put_uint(o, end, (uint16_t)va_arg(ap, unsigned));
		}
	}
	va_end(ap);
	MAV_SEND(STATUSTEXT, &p);
}

void mav_command_ack(uint16_t command, uint8_t result, uint8_t progress, uint8_t sys, uint8_t comp)
{
	mavlink_command_ack_t p = {
		.command = command,
		.result = result,
		.progress = progress,
		.result_param2 = 0,
		.target_system = sys,
		.target_component = comp,
	};
	MAV_SEND(COMMAND_ACK, &p);
}
