#include "mav.h"

#include "cal.h"
#include "cmd.h"
#include "crc16.h"
#include "flash.h"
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
	MAV_RX_T(FILE_TRANSFER_PROTOCOL, file_transfer_protocol),
};
/* The longest payload kept: the messages' but FILE_TRANSFER_PROTOCOL's, whose first bytes
 * (the FTP header) are all the NAK needs; its frames are CRC-checked on the way in, up to
 * MAV_RX_LONG bytes of payload (a frame's bytes then fit mav_rx_n's count). */
#define MAV_RX_MAX MAVLINK_MSG_ID_RIG_CAL_SET_LEN
#define MAV_RX_LONG (255 - MAVLINK_NUM_NON_PAYLOAD_BYTES)
#define MAV_FTP_HDR 7   /* target_network, _system, _component, seq (2), session, opcode */
_Static_assert(MAVLINK_MSG_ID_COMMAND_LONG_LEN <= MAV_RX_MAX, "COMMAND_LONG does not fit mav_rx");
/* Bytes parsed per mav_poll() at most: a frame of the longest message we keep. */
#define MAV_RX_TURN (MAVLINK_NUM_NON_PAYLOAD_BYTES + MAV_RX_MAX)

/* A frame: header (10) and payload, the payload zero-filled to the message's length (MAVLink
 * 2 senders trim trailing zeros), kept up to MAV_RX_MAX bytes; the CRC runs as bytes come,
 * and mav_rx[0] (the start byte's place) holds the CRC's first byte until the second. */
static uint8_t mav_rx[MAVLINK_NUM_HEADER_BYTES + MAV_RX_MAX];
static uint8_t mav_rx_n;
static uint16_t mav_rx_crc;
static uint16_t mav_drops;
/* Noise on the receive line (bytes that start no frame) costs the RX interrupt and the parser
 * ~90 cycles a byte: a flood at line rate would take over half of the CPU. Past
 * MAV_RX_NOISE_MAX such bytes within a 4 ms tick the receiver pauses until the tick after
 * next (4-8 ms): at most ~4 % of the CPU then. A ground station's chatter (whole frames of
 * messages we do not take, ~100 bytes a second) stays far below. */
#define MAV_RX_NOISE_MAX 64
static uint8_t mav_rx_noise, mav_rx_paused;
static uint16_t mav_rx_pauses;

/* MAVLink FTP has no server here: every request is answered with a NAK, ERR_UnknownCommand
 * (the FTP protocol's answer to an operation the server does not implement), so that a client
 * falls back at once instead of after its time-outs (AUTOPILOT_VERSION does not claim
 * MAV_PROTOCOL_CAPABILITY_FTP either). Sent short: the zeros after it are trimmed anyway. */
#define FTP_OP_NAK 129
#define FTP_ERR_UNKNOWN_COMMAND 7
/* The request's payload in place (the frame is done with): the reply's header over its own. */
static void mav_ftp_nak(uint8_t *p, uint8_t sys, uint8_t comp)
{
	uint16_t seq = (p[3] | (uint16_t)p[4] << 8) + 1;
	p[0] = 0;   /* target_network */
	p[1] = sys;
	p[2] = comp;
	p[3] = (uint8_t)seq;
	p[4] = (uint8_t)(seq >> 8);
	/* p[5]: the session, as it was */
	p[8] = p[6];   /* req_opcode */
	p[6] = FTP_OP_NAK;
	p[7] = 1;   /* size: the error code */
	memset(p + 9, 0, 6);   /* burst_complete, padding, offset */
	p[15] = FTP_ERR_UNKNOWN_COMMAND;
	mav_send(MAVLINK_MSG_ID_FILE_TRANSFER_PROTOCOL, p,
		 16 | (uint16_t)MAVLINK_MSG_ID_FILE_TRANSFER_PROTOCOL_CRC << 8);
}

/* The payload as the generated struct (its layout is the wire layout), addressed to us. */
static void mav_dispatch(uint16_t msgid, void *pl, uint8_t sys, uint8_t comp)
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
	case MAVLINK_MSG_ID_FILE_TRANSFER_PROTOCOL:
		mav_ftp_nak(pl, sys, comp);
		break;
	}
}

/* The table entry of the frame's message id, if we take it at this length. */
static bool mav_rx_find(struct mav_rx_msg *e)
{
	uint8_t len = mav_rx[1];
	uint16_t msgid = mav_rx[7] | (uint16_t)mav_rx[8] << 8;
	if (mav_rx[9])
		return false;   /* ids beyond 65535: none of ours */
	for (uint8_t i = 0; i < sizeof mav_rx_table / sizeof mav_rx_table[0]; i++) {
		memcpy_P(e, &mav_rx_table[i], sizeof *e);
		if (e->msgid == msgid && len <= e->len)
			return true;
	}
	return false;
}

/* A complete frame whose CRC matched: zero-fill, check the target, dispatch. */
static void mav_frame(const struct mav_rx_msg *e)
{
	uint8_t len = mav_rx[1], keep = e->len < MAV_RX_MAX ? e->len : MAV_RX_MAX;
	uint8_t *pl = mav_rx + MAVLINK_NUM_HEADER_BYTES;
	if (len < keep)
		memset(pl + len, 0, keep - len);
	if (e->target != 0xFF) {
		uint8_t sys = pl[e->target], comp = pl[e->target + 1];
		if ((sys && sys != BOARD_SYSID) || (comp && comp != BOARD_COMPID))
			return;
	}
	mav_dispatch(e->msgid, pl, mav_rx[5], mav_rx[6]);
}

/* One CRC step of the frame coming in (one copy of the steps for both of its callers). */
__attribute__((noinline)) static uint16_t mav_rx_step(uint8_t c)
{
	return mav_rx_crc = crc16_step(mav_rx_crc, c);
}

__attribute__((noinline))
FLASH_LEAN void mav_poll(void)
{
	int16_t c;
	/* One message per call, and at most MAV_RX_TURN bytes: the sample path gets its turn
	 * between calls however fast bytes come (a flood of bytes that make no frame). */
	for (uint8_t k = MAV_RX_TURN; k && (c = uart_read()) >= 0; k--) {
		uint8_t n = mav_rx_n, end = MAVLINK_NUM_HEADER_BYTES + mav_rx[1];
		/* Resynchronise on the start byte; drop frames longer than MAV_RX_LONG, and
		 * signed or otherwise flagged ones (incompat_flags), at once. */
		if ((n == 0 && c != MAVLINK_STX) || (n == 1 && c > MAV_RX_LONG) || (n == 2 && c)) {
			mav_rx_n = 0;
			if (++mav_rx_noise >= MAV_RX_NOISE_MAX) {
				uart_rx_pause();
				mav_rx_paused = 2;
				mav_rx_pauses++;
				return;
			}
			continue;
		}
		mav_rx_n = n + 1;
		if (n == 0) {
			mav_rx_crc = 0xFFFF;   /* the start byte is outside the CRC */
		} else if (n < end) {
			if (n < sizeof mav_rx)
				mav_rx[n] = (uint8_t)c;
			mav_rx_step((uint8_t)c);
		} else if (n == end) {
			mav_rx[0] = (uint8_t)c;   /* the CRC's low byte, until the high one is in */
		} else {   /* the CRC, after the message's CRC extra */
			struct mav_rx_msg e;
			mav_rx_n = 0;
			if (mav_rx_find(&e) && mav_rx_step(e.crc_extra) == (mav_rx[0] | (uint16_t)c << 8)) {
				mav_frame(&e);
				return;
			}
		}
	}
}

/* The generated finalize routine, leaner: MAVLink 2 only, no signing, CRC in avr-libc's
 * assembly, bytes straight into the TX ring. It took ~4,000 cycles for a RIG_SAMPLE. */
static uint8_t mav_tx_seq;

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

/* A small printf for STATUSTEXT (avr-libc's vfprintf costs 1.4 KB of flash): %S flash string,
 * %s RAM string of at most 16 characters (a param_id need not be terminated), %u a 16-bit
 * unsigned integer, %x one byte as two hex digits. Output stops at the field's 50 characters. */
/* A number as text into d (7 bytes, written from the end): the start of its digits. */
static char *mav_num(char *d, char conv, uint16_t u)
{
	char *o = d + 6;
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
			t = mav_num(num, c, (uint16_t)*ap++);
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
