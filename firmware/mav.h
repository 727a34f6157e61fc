/* MAVLink over the UART: the generated rig dialect, configured for 2 KB of SRAM, plus the
 * firmware's senders. mav.c is the only file that calls into the generated code. */
#ifndef MAV_H
#define MAV_H

#include "board.h"
#include "uart.h"

#include <avr/pgmspace.h>
#include <stdbool.h>
#include <stdint.h>

/* The generated headers give the message structs, ids, lengths and CRC extras; framing in
 * both directions is mav.c's own (flash). One channel, no signing. */
#define MAVLINK_COMM_NUM_BUFFERS 1
#define MAVLINK_NO_SIGN_PACKET
#define MAVLINK_NO_SIGNATURE_CHECK
#include <rig/mavlink.h>

/* Parse what has arrived (in the main loop, never in an ISR) and dispatch a complete message. */
void mav_poll(void);
/* Every 4 ms tick: the receive noise guard's window (mav.c). */
void mav_tick(void);
/* Times the noise guard paused the receiver since the last call. */
uint16_t mav_take_rx_pauses(void);

/* Send a generated message struct (its layout is the wire layout: little-endian, aligned
 * fields). One finalize routine for every message keeps flash small; length and CRC extra
 * travel in one word (all ids the firmware sends are below 65536). */
void mav_send(uint16_t msgid, const void *payload, uint16_t len_crc);
/* (a frame must fit the TX ring whole: uart_frame_begin) */
#define MAV_LEN_CRC(NAME) (MAVLINK_MSG_ID_##NAME##_LEN | (uint16_t)MAVLINK_MSG_ID_##NAME##_CRC << 8 | \
	0 * sizeof(struct { _Static_assert(MAVLINK_MSG_ID_##NAME##_LEN + MAVLINK_NUM_NON_PAYLOAD_BYTES < \
					   UART_TX_SIZE, "frame larger than the TX ring"); int x; }))
#define MAV_SEND(NAME, p) mav_send(MAVLINK_MSG_ID_##NAME, (p), MAV_LEN_CRC(NAME))
/* Streams drop a frame rather than wait for room, so telemetry never blocks the sample loop;
 * drops are counted and reported. */
bool mav_room(uint8_t payload_len);
/* Room for a message and a RIG_SAMPLE after it: the slow messages leave the next record its
 * room, so that they never cost one. */
#define MAV_ROOM_BESIDE_RECORD(NAME) \
	mav_room(MAVLINK_MSG_ID_##NAME##_LEN + MAVLINK_NUM_NON_PAYLOAD_BYTES + MAVLINK_MSG_ID_RIG_SAMPLE_LEN)
void mav_try_send(uint16_t msgid, const void *payload, uint16_t len_crc);
#define MAV_TRY_SEND(NAME, p) mav_try_send(MAVLINK_MSG_ID_##NAME, (p), MAV_LEN_CRC(NAME))
/* Stream frames dropped since the last call: no room in the TX ring, or (counted by the
 * sample path) no CPU left before the next sample. */
uint16_t mav_take_drops(void);
void mav_count_drop(void);

/* STATUSTEXT from a flash format string: %S flash string, %s param_id, %u %x (mav.c), with
 * up to two arguments. Fixed-argument underneath: a variadic call pushes its arguments on the
 * stack and takes them off again at every call site. */
void mav_text_P(uint8_t severity, const char *fmt_P, uintptr_t a, uintptr_t b);
#define MAV_TEXT_AB(x, a, b, ...) (uintptr_t)(a), (uintptr_t)(b)
#define mav_statustext_P(severity, fmt_P, ...) \
	mav_text_P(severity, fmt_P, MAV_TEXT_AB(~, ##__VA_ARGS__, 0, 0))
void mav_command_ack(uint16_t command, uint8_t result, uint8_t progress, uint8_t sys, uint8_t comp);

#endif
