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

/* Send a generated message struct (its layout is the wire layout: little-endian, aligned
 * fields). One finalize routine for every message keeps flash small. */
void mav_send(uint32_t msgid, const void *payload, uint8_t min_len, uint8_t len, uint8_t crc_extra);
#define MAV_SEND(NAME, p) mav_send(MAVLINK_MSG_ID_##NAME, (p), MAVLINK_MSG_ID_##NAME##_MIN_LEN, \
				   MAVLINK_MSG_ID_##NAME##_LEN, MAVLINK_MSG_ID_##NAME##_CRC)
/* Streams drop a frame rather than wait for room, so telemetry never blocks the sample loop;
 * drops are counted and reported. */
bool mav_room(uint8_t payload_len);
#define MAV_TRY_SEND(NAME, p) (mav_room(MAVLINK_MSG_ID_##NAME##_LEN) ? (MAV_SEND(NAME, p), true) \
				: (mav_count_drop(), false))
void mav_count_drop(void);
/* Stream frames dropped since the last call. */
uint16_t mav_take_drops(void);

void mav_heartbeat(uint8_t system_status);
/* STATUSTEXT from a flash format string: %S flash string, %s param_id, %u %d %x (mav.c). */
void mav_statustext_P(uint8_t severity, const char *fmt_P, ...);
void mav_command_ack(uint16_t command, uint8_t result, uint8_t progress, uint8_t sys, uint8_t comp);

#endif
