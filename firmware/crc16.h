/* CRC-16/MCRF4XX, MAVLink's "X.25" checksum, one byte at a time: avr-libc's
 * _crc_ccitt_update body, inline (the compiler calls that inline function out of line: 38
 * cycles a byte instead of 17). uart.c's frame writer has the same steps in its copy loop. */
#ifndef CRC16_H
#define CRC16_H

#include <stdint.h>

static inline __attribute__((always_inline)) uint16_t crc16_step(uint16_t crc, uint8_t d)
{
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
	return crc;
}

#endif
