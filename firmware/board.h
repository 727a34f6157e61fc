/* The Uno as the rig wires it: pins, clock, link identity (docs/interfaces.md). */
#ifndef BOARD_H
#define BOARD_H

#include <avr/io.h>

/* Debug pin PB0 (Arduino D8): high while a sample is processed. */
#define BOARD_DBG_DDR   DDRB
#define BOARD_DBG_PORT  PORTB
#define BOARD_DBG_BIT   PB0
#define board_dbg_high() (BOARD_DBG_PORT |= _BV(BOARD_DBG_BIT))
#define board_dbg_low()  (BOARD_DBG_PORT &= ~_BV(BOARD_DBG_BIT))

/* MPU6050 INT on PD2 (INT0, Arduino D2), active-high pulse. */
#define BOARD_INT_BIT   PD2

/* I2C lines, used directly only for bus recovery. */
#define BOARD_SDA_BIT   PC4
#define BOARD_SCL_BIT   PC5

/* MAVLink identity: system 1, MAV_COMP_ID_AUTOPILOT1. */
#define BOARD_SYSID     1
#define BOARD_COMPID    1

#endif
