#include "twi.h"

#include "board.h"
#include "clock.h"

#include <avr/interrupt.h>
#include <avr/io.h>
#include <util/delay.h>
#include <util/twi.h>

static uint8_t twi_sla;        /* SLA+W */
static uint8_t twi_reg;
/* used by name in the ISR's assembly fast path */
uint8_t *twi_buf __attribute__((used));
uint8_t twi_len __attribute__((used)), twi_idx __attribute__((used));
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

/* Inlined, also into the data-ready interrupt (mpu_read_begin): a call there made its prologue
 * save every call-clobbered register, ~25 cycles more before the read's START at each sample. */
__attribute__((always_inline)) inline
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

/* Data byte received and ACKed: 13 of the 19 interrupts of a 14-byte burst read. Its fast path
 * here stores the byte and ACKs or NACKs the next in ~45 cycles; every other state goes to the
 * C handler below (the C version of this path took ~90 cycles). Both are stamped here, for
 * the idle count. Like any naked ISR it must not assume r1 is zero: the interrupted code may
 * be in the middle of a mul. */
ISR(TWI_vect, ISR_NAKED)
{
	__asm__ volatile(
		CLOCK_WAKE_SAVE_ASM
		"	lds r24, %[twsr]\n"
		"	andi r24, 0xF8\n"
		"	cpi r24, %[data_ack]\n"
		"	breq 1f\n"
		CLOCK_WAKE_RESTORE_ASM
		"	rjmp __vector_twi_states\n"
		"1:	push r30\n"
		"	push r31\n"
		"	lds r25, twi_idx\n"
		"	lds r30, twi_buf\n"
		"	lds r31, twi_buf+1\n"
		"	add r30, r25\n"
		"	brcc 4f\n"
		"	inc r31\n"
		"4:	lds r24, %[twdr]\n"
		"	st Z, r24\n"
		"	inc r25\n"
		"	sts twi_idx, r25\n"
		/* ACK the next byte unless it is the last */
		"	inc r25\n"
		"	lds r24, twi_len\n"
		"	cp r25, r24\n"
		"	ldi r24, %[go_ack]\n"
		"	brlo 3f\n"
		"	ldi r24, %[go]\n"
		"3:	sts %[twcr], r24\n"
		"	pop r31\n"
		"	pop r30\n"
		CLOCK_WAKE_RESTORE_ASM
		"	reti\n"
		:
		: [twsr] "i"(_SFR_MEM_ADDR(TWSR)), [twdr] "i"(_SFR_MEM_ADDR(TWDR)),
		  [twcr] "i"(_SFR_MEM_ADDR(TWCR)), [data_ack] "i"(TW_MR_DATA_ACK),
		  [go_ack] "i"(TWI_GO | _BV(TWEA)), [go] "i"(TWI_GO),
		  CLOCK_WAKE_OPERANDS(CLOCK_WAKE_SAVED));
}

/* The TWI interrupt's other states: the fast path above jumps here with every register as
 * the interrupt found it, the wake-up stamped */
/* (named __vector_* so that the compiler accepts it as a signal handler; it is in no table) */
__attribute__((signal, used)) void __vector_twi_states(void);
void __vector_twi_states(void)
{
	uint8_t end = TWI_GOING;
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
