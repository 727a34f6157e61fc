#include "twi.h"

#include "board.h"
#include "clock.h"

#include <avr/interrupt.h>
#include <avr/io.h>
#include <util/delay.h>
#include <util/twi.h>

static uint8_t twi_sla;        /* SLA+W */
static uint8_t twi_reg;
static uint8_t *twi_buf;
static uint8_t twi_len, twi_idx;
static bool twi_read, twi_reg_sent;
static volatile uint8_t twi_st = TWI_IDLE;
static volatile uint16_t twi_stamp;

#define TWI_GO   (_BV(TWEN) | _BV(TWIE) | _BV(TWINT))

void twi_init(void)
{
	PORTC |= _BV(BOARD_SDA_BIT) | _BV(BOARD_SCL_BIT);   /* weak pull-ups; boards add 4.7k */
	TWSR = 0;                                           /* prescaler 1 */
	TWBR = (uint8_t)((F_CPU / TWI_HZ - 16) / 2);        /* 12 at 16 MHz */
	TWCR = _BV(TWEN);
	twi_st = TWI_IDLE;
}

void twi_start(uint8_t addr, uint8_t reg, uint8_t *buf, uint8_t n, bool read)
{
	/* A STOP still going out (~2.5 us) must finish before the next START. Bounded: the
	 * emulator may never clear TWSTO. */
	for (uint8_t i = 0; (TWCR & _BV(TWSTO)) && i < 100; i++)
		;
	twi_sla = (uint8_t)(addr << 1);
	twi_reg = reg;
	twi_buf = buf;
	twi_len = n;
	twi_idx = 0;
	twi_read = read;
	twi_reg_sent = false;
	twi_st = TWI_BUSY;
	TWCR = TWI_GO | _BV(TWSTA);
}

uint8_t twi_state(void)
{
	return (uint8_t)twi_st;
}

uint16_t twi_done_stamp(void)
{
	return twi_stamp;
}

#define TWI_GOING 0xFF   /* no end yet: not a twi_state */

ISR(TWI_vect)
{
	uint8_t end = TWI_GOING;
	CLOCK_WAKE();
	switch (TW_STATUS) {
	case TW_START:
	case TW_REP_START:
		/* After the register byte only a read restarts, so a restart means SLA+R. */
		TWDR = twi_reg_sent ? (uint8_t)(twi_sla | TW_READ) : twi_sla;
		TWCR = TWI_GO;
		break;
	case TW_MT_SLA_ACK:
	case TW_MT_DATA_ACK:   /* simavr 1.6 reports SLA+W ACK as this too: same action */
		if (!twi_reg_sent) {
			twi_reg_sent = true;
			TWDR = twi_reg;
			TWCR = TWI_GO;
		} else if (twi_read) {
			TWCR = TWI_GO | _BV(TWSTA);
		} else if (twi_idx < twi_len) {
			TWDR = twi_buf[twi_idx++];
			TWCR = TWI_GO;
		} else {
			end = TWI_IDLE;
		}
		break;
	case TW_MR_DATA_ACK:
		twi_buf[twi_idx++] = TWDR;
		/* fall through */
	case TW_MR_SLA_ACK:
		/* ACK every byte but the last, which is NACKed to end the read. */
		TWCR = (uint8_t)((uint8_t)(twi_idx + 1) < twi_len ? TWI_GO | _BV(TWEA) : TWI_GO);
		break;
	case TW_MR_DATA_NACK:
		twi_buf[twi_idx++] = TWDR;
		end = TWI_IDLE;
		break;
	case TW_MT_SLA_NACK:
	case TW_MT_DATA_NACK:
	case TW_MR_SLA_NACK:
		end = TWI_ERR_NACK;
		break;
	case TW_MT_ARB_LOST:
		TWCR = _BV(TWEN) | _BV(TWINT);   /* release the bus, no STOP: it is not ours */
		twi_st = TWI_ERR_ARB;
		clock_events |= CLOCK_EV_TWI;
		break;
	default:   /* TW_BUS_ERROR and anything unexpected */
		end = TWI_ERR_BUS;
		break;
	}
	if (end != TWI_GOING) {   /* STOP, stamp, done */
		TWCR = _BV(TWEN) | _BV(TWINT) | _BV(TWSTO);
		twi_stamp = clock_stamp();
		twi_st = end;
		clock_events |= CLOCK_EV_TWI;
	}
}

void twi_recover(void)
{
	TWCR = 0;   /* hand SDA/SCL back to the port */
	DDRC &= ~(_BV(BOARD_SDA_BIT) | _BV(BOARD_SCL_BIT));
	PORTC |= _BV(BOARD_SDA_BIT) | _BV(BOARD_SCL_BIT);
	/* A slave stuck mid-byte holds SDA low; up to 9 clocks let it finish and release. */
	for (uint8_t i = 0; i < 9 && !(PINC & _BV(BOARD_SDA_BIT)); i++) {
		PORTC &= ~_BV(BOARD_SCL_BIT);
		DDRC |= _BV(BOARD_SCL_BIT);
		_delay_us(5);
		DDRC &= ~_BV(BOARD_SCL_BIT);
		PORTC |= _BV(BOARD_SCL_BIT);
		_delay_us(5);
	}
	/* STOP: SDA rises while SCL is high. */
	PORTC &= ~_BV(BOARD_SDA_BIT);
	DDRC |= _BV(BOARD_SDA_BIT);
	_delay_us(5);
	DDRC &= ~_BV(BOARD_SDA_BIT);
	PORTC |= _BV(BOARD_SDA_BIT);
	_delay_us(5);
	twi_init();
}
