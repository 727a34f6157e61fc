#include "mav.h"

#include "cal.h"
#include "cmd.h"
#include "crc16.h"
#include "param.h"
#include "sample.h"

#include <avr/pgmspace.h>
#include <stddef.h>
#include <string.h>

/* Receiving. The generated parser (mavlink_frame_char_buffer and the decoders) costs ~1.4 KB
 * of flash, which the 32 KB part does not have to spare; this framer accepts exactly what
 * the firmware needs: unsigned MAVLink 2 frames of the messages below, CRC-checked. */

/* CRC extra and longest payload of the messages the firmware accepts; any other id is
 * dropped like a frame with a bad CRC. */
struct mav_rx_msg {
	uint16_t msgid;
	uint8_t crc_extra, len;
	uint8_t target;   /* offset of target_system (target_component follows), or 0xFF */
};
#define MAV_RX(NAME, t) { MAVLINK_MSG_ID_##NAME, MAVLINK_MSG_ID_##NAME##_CRC, \
			  MAVLINK_MSG_ID_##NAME##_LEN, t }
#define MAV_RX_T(NAME, s) MAV_RX(NAME, offsetof(mavlink_##s##_t, target_system))
static const struct mav_rx_msg mav_rx_table[] PROGMEM = {
	MAV_RX_T(PARAM_REQUEST_READ, param_request_read),
	MAV_RX_T(PARAM_REQUEST_LIST, param_request_list),
	MAV_RX_T(PARAM_SET, param_set),
	MAV_RX_T(COMMAND_LONG, command_long),
	MAV_RX(RIG_INJECT, 0xFF),
	MAV_RX_T(RIG_CAL_SET, rig_cal_set),
};
#define MAV_RX_MAX MAVLINK_MSG_ID_RIG_CAL_SET_LEN
_Static_assert(MAVLINK_MSG_ID_COMMAND_LONG_LEN <= MAV_RX_MAX, "COMMAND_LONG does not fit mav_rx");
/* Bytes parsed per mav_poll() at most: a frame of the longest message we accept. */
#define MAV_RX_TURN (MAVLINK_NUM_NON_PAYLOAD_BYTES + MAV_RX_MAX)

/* A frame: header (10), payload, CRC (2); the payload zero-filled to the message's length
 * (MAVLink 2 senders trim trailing zeros). */
static uint8_t mav_rx[MAVLINK_NUM_HEADER_BYTES + MAV_RX_MAX + 2];
static uint8_t mav_rx_n;
static uint16_t mav_drops;
/* Noise on the receive line (bytes that start no frame) costs the RX interrupt and the parser
 * ~90 cycles a byte: a flood at line rate would take over half of the CPU. Past
 * MAV_RX_NOISE_MAX such bytes within a 4 ms tick the receiver pauses until the tick after
 * next (4-8 ms): at most ~4 % of the CPU then. A ground station's chatter (whole frames of
 * messages we do not take, ~100 bytes a second) stays far below. */
#define MAV_RX_NOISE_MAX 64
static uint8_t mav_rx_noise, mav_rx_paused;
static uint16_t mav_rx_pauses;

static uint16_t mav_crc(uint16_t crc, const uint8_t *p, uint8_t n);

/* The payload as the generated struct (its layout is the wire layout), addressed to us. */
static void mav_dispatch(uint16_t msgid, const void *pl, uint8_t sys, uint8_t comp)
{
	switch (msgid) {
	case MAVLINK_MSG_ID_RIG_INJECT:
		sample_on_inject(pl);
		break;
	case MAVLINK_MSG_ID_PARAM_REQUEST_LIST:
		param_on_request_list();
		break;
	case MAVLINK_MSG_ID_PARAM_REQUEST_READ: {
		const mavlink_param_request_read_t *p = pl;
		param_on_request_read(p->param_id, p->param_index);
		break;
	}
	case MAVLINK_MSG_ID_PARAM_SET: {
		const mavlink_param_set_t *p = pl;
		param_on_set(p->param_id, p->param_value);
		break;
	}
	case MAVLINK_MSG_ID_COMMAND_LONG:
		cmd_on_long(pl, sys, comp);
		break;
	case MAVLINK_MSG_ID_RIG_CAL_SET:
		cal_on_set(pl);
		break;
	}
}

/* A complete frame in mav_rx: check and dispatch it. */
static void mav_frame(void)
{
	uint8_t len = mav_rx[1];
	uint16_t msgid = mav_rx[7] | (uint16_t)mav_rx[8] << 8;
	if (mav_rx[9])
		return;   /* ids beyond 65535: none of ours */
	for (uint8_t i = 0; i < sizeof mav_rx_table / sizeof mav_rx_table[0]; i++) {
		struct mav_rx_msg e;
		memcpy_P(&e, &mav_rx_table[i], sizeof e);
		if (e.msgid != msgid || len > e.len)
			continue;
		uint8_t *pl = mav_rx + MAVLINK_NUM_HEADER_BYTES;
		uint16_t crc = mav_crc(0xFFFF, mav_rx + 1, MAVLINK_NUM_HEADER_BYTES - 1 + len);
		crc = mav_crc(crc, &e.crc_extra, 1);
		if ((pl[len] | (uint16_t)pl[len + 1] << 8) != crc)
			return;
		memset(pl + len, 0, e.len - len);
		if (e.target != 0xFF) {
			uint8_t sys = pl[e.target], comp = pl[e.target + 1];
			if ((sys && sys != BOARD_SYSID) || (comp && comp != BOARD_COMPID))
				return;
		}
		mav_dispatch(msgid, pl, mav_rx[5], mav_rx[6]);
		return;
	}
}

__attribute__((noinline))
void mav_poll(void)
{
	int16_t c;
	/* One message per call, and at most MAV_RX_TURN bytes: the sample path gets its turn
	 * between calls however fast bytes come (a flood of bytes that make no frame). */
	for (uint8_t k = MAV_RX_TURN; k && (c = uart_read()) >= 0; k--) {
		uint8_t n = mav_rx_n;
		/* Resynchronise on the start byte; drop frames too long for us, and signed or
		 * otherwise flagged ones (incompat_flags), at once. */
		if ((n == 0 && c != MAVLINK_STX) || (n == 1 && c > MAV_RX_MAX) || (n == 2 && c)) {
			mav_rx_n = 0;
			if (++mav_rx_noise >= MAV_RX_NOISE_MAX) {
				uart_rx_pause();
				mav_rx_paused = 2;
				mav_rx_pauses++;
				return;
			}
			continue;
		}
		mav_rx[n++] = (uint8_t)c;
		mav_rx_n = n;
		if (n >= MAVLINK_NUM_HEADER_BYTES && n == MAVLINK_NUM_NON_PAYLOAD_BYTES + mav_rx[1]) {
			mav_rx_n = 0;
			mav_frame();
			return;
		}
	}
}

/* The generated finalize routine, leaner: MAVLink 2 only, no signing, CRC in avr-libc's
 * assembly, bytes straight into the TX ring. It took ~4,000 cycles for a RIG_SAMPLE. */
static uint8_t mav_tx_seq;

/* CRC-16/MCRF4XX over a received buffer. */
static uint16_t mav_crc(uint16_t crc, const uint8_t *p, uint8_t n)
{
	while (n--)
		crc = crc16_step(crc, *p++);
	return crc;
}

void mav_send(uint16_t msgid, const void *payload, uint16_t len_crc)
{
	const uint8_t *p = payload;
	uint8_t len = (uint8_t)len_crc, crc_extra = (uint8_t)(len_crc >> 8);
	while (len > 1 && p[len - 1] == 0)   /* MAVLink 2 trims trailing zeros */
		len--;
	uint8_t hdr[MAVLINK_NUM_HEADER_BYTES] = {
		MAVLINK_STX, len, 0, 0, mav_tx_seq++, BOARD_SYSID, BOARD_COMPID,
		(uint8_t)msgid, (uint8_t)(msgid >> 8), 0,
	};
	/* One pass: each byte goes into the TX ring with its CRC step on the way. */
	uart_frame_begin(len + MAVLINK_NUM_NON_PAYLOAD_BYTES);
	uart_frame_put(hdr, 1, 0);   /* the start byte is outside the CRC */
	uint16_t crc = uart_frame_put(hdr + 1, sizeof hdr - 1, 0xFFFF);
	crc = uart_frame_put(p, len, crc);
	crc = crc16_step(crc, crc_extra);
	uint8_t ck[2] = { (uint8_t)crc, (uint8_t)(crc >> 8) };
	uart_frame_put(ck, sizeof ck, 0);
	uart_frame_end();
}

bool mav_room(uint8_t payload_len)
{
	return uart_tx_free() >= payload_len + MAVLINK_NUM_NON_PAYLOAD_BYTES;
}

void mav_try_send(uint16_t msgid, const void *payload, uint16_t len_crc)
{
	if (mav_room((uint8_t)len_crc))
		mav_send(msgid, payload, len_crc);
	else
		mav_drops++;
}

void mav_count_drop(void)
{
	mav_drops++;
}

void mav_tick(void)
{
	mav_rx_noise = 0;
	if (mav_rx_paused && !--mav_rx_paused) {
		mav_rx_n = 0;
		uart_rx_resume();
	}
}

uint16_t mav_take_rx_pauses(void)
{
	uint16_t n = mav_rx_pauses;
	mav_rx_pauses = 0;
	return n;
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
/* A number as text into d (7 bytes, written from the end): the start of its digits. */
static char *mav_num(char *d, char conv, int16_t v)
{
	char *o = d + 6;
	bool neg = conv == 'd' && v < 0;
	uint16_t u = neg ? (uint16_t)-v : (uint16_t)v;
	uint8_t base = 10, min = 1, nd = 0;
	if (conv == 'x') {   /* one byte, two digits */
		base = 16;
		min = 2;
		u &= 0xFF;
	}
	*o = 0;
	do {
		uint8_t k = u % base;
		*--o = (char)(k < 10 ? '0' + k : 'A' + k - 10);
		u /= base;
	} while (++nd < min || u);
	if (neg)
		*--o = '-';
	return o;
}

__attribute__((noinline))
void mav_text_P(uint8_t severity, const char *fmt_P, uintptr_t a, uintptr_t b)
{
	mavlink_statustext_t p;
	uint8_t n = 0;
	uintptr_t arg[2] = { a, b }, *ap = arg;
	memset(&p, 0, sizeof p);
	p.severity = severity;
	for (char c; (c = (char)pgm_read_byte(fmt_P++));) {
		if (c != '%') {   /* most of the text: straight in (~10 cycles a character) */
			if (n < sizeof p.text)
				p.text[n++] = c;
			continue;
		}
		/* A conversion is a string appended by the one loop below. */
		char num[7];
		const char *t = num;
		bool flash = false;
		uint8_t max = sizeof p.text;
		if ((c = (char)pgm_read_byte(fmt_P++)) == 'S') {
			t = (const char *)*ap++;
			flash = true;
		} else if (c == 's') {
			t = (const char *)*ap++;
			max = 16;
		} else {
			t = mav_num(num, c, (int16_t)*ap++);
		}
		for (uint8_t i = 0; i < max && n < sizeof p.text; i++) {
			char ch = flash ? (char)pgm_read_byte(t + i) : t[i];
			if (!ch)
				break;
			p.text[n++] = ch;
		}
	}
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
