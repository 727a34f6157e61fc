/* Corrections to simavr 1.6's TWI master, so that polled masters and status-checking drivers
 * (as in many Arduino libraries) see what the ATmega328P datasheet specifies. */
#include <simavr/avr_twi.h>
#include <simavr/sim_io.h>
#include "harness.h"

#define TWSR_ADDR 0xB9
#define TWCR_ADDR 0xBC
#define TWINT_BIT 0x80
#define TWEN_BIT 0x04

static int sla_w_pending; /* the master just sent SLA+W: the next status is an address one */

/* 1.6 leaves TWINT set after the firmware writes 1 to it ("sticky"), so a polled master never
 * waits. Runs after simavr's own TWCR handler: clear the flag as the hardware does; the TWI's
 * state timer sets it again when the bus operation completes. */
static void twcr_write(avr_t *avr, avr_io_addr_t addr, uint8_t v, void *p)
{
	(void)addr; (void)p;
	if ((v & TWINT_BIT) && (v & TWEN_BIT))
		avr->data[TWCR_ADDR] &= ~TWINT_BIT;
}

static void master_out(avr_irq_t *irq, uint32_t value, void *p)
{
	(void)irq; (void)p;
	avr_twi_msg_irq_t m = { .u.v = value };
	sla_w_pending = (m.u.twi.msg & TWI_COND_START) && !(m.u.twi.addr & 1);
}

/* 1.6 reports SLA+W ACK/NACK with the data codes 0x28/0x30; the datasheet says 0x18/0x20. */
static void status_set(avr_irq_t *irq, uint32_t value, void *p)
{
	(void)irq;
	avr_t *avr = p;
	if (!sla_w_pending)
		return;
	sla_w_pending = 0;
	if (value == 0x28 || value == 0x30)
		avr->data[TWSR_ADDR] = (avr->data[TWSR_ADDR] & 0x07) | (value - 0x10);
}

void twi_fix_attach(avr_t *avr)
{
	avr_register_io_write(avr, TWCR_ADDR, twcr_write, NULL);
	avr_irq_register_notify(avr_io_getirq(avr, AVR_IOCTL_TWI_GETIRQ(0), TWI_IRQ_OUTPUT),
			master_out, NULL);
	avr_irq_register_notify(avr_io_getirq(avr, AVR_IOCTL_TWI_GETIRQ(0), TWI_IRQ_STATUS),
			status_set, avr);
}
