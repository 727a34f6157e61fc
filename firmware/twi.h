/* TWI (I2C) master, interrupt driven: one register-addressed transfer at a time. */
#ifndef TWI_H
#define TWI_H

#include <stdbool.h>
#include <stdint.h>

#define TWI_HZ 400000UL

enum twi_state {
	TWI_IDLE,
	TWI_BUSY,
	TWI_ERR_NACK,   /* address or data not acknowledged */
	TWI_ERR_ARB,    /* arbitration lost: another master or a glitch */
	TWI_ERR_BUS,    /* illegal START/STOP seen */
};

void twi_init(void);

/* Start "write reg, then write n bytes" (read=false) or "write reg, repeated START, read n
 * bytes" (read=true) on 7-bit address addr. buf must stay valid until the transfer ends. The
 * caller checks twi_state() and times the transfer out with twi_recover(). */
void twi_start(uint8_t addr, uint8_t reg, uint8_t *buf, uint8_t n, bool read);

uint8_t twi_state(void);

/* Timer1 stamp taken in the interrupt that completed the last transfer. */
uint16_t twi_done_stamp(void);

/* Abort whatever is in flight, clock a stuck slave free (9 SCL pulses + STOP), re-init. */
void twi_recover(void);

#endif
