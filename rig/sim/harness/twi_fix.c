/* Corrections to simavr 1.6's TWI master, so that polled masters and status-checking drivers
 * (as in many Arduino libraries) see what the ATmega328P datasheet specifies, with the bus
 * timing TWBR sets. */
#include <string.h>
#include <simavr/avr_twi.h>
#include <simavr/sim_cycle_timers.h>
#include <simavr/sim_io.h>
#include "harness.h"

#define TWSR_ADDR 0xB9
#define TWCR_ADDR 0xBC
#define TWINT_BIT 0x80
#define TWSTA_BIT 0x20
#define TWEN_BIT 0x04

#define TWBR_ADDR 0xB8

static int sla_w_pending;
static int bus_low;
static unsigned bus_slow = 1; /* a slave stretching SCL: every period this many times as long */
static avr_io_t *twi; /* simavr's TWI module: the param of its state timer */

/* 1.6 completes a data byte in 9 us and START or SLA+W at once, whatever TWBR says (a 400 kHz
 * bus takes 22.5 us per byte). simavr's TWCR handler, which runs just before this hook, has
 * just armed its state timer: re-arm it with the real duration, 9 SCL periods per byte, 1 per
 * START. */
static void bus_timing(avr_t *avr, uint8_t twcr)
{
	for (avr_cycle_timer_slot_p t = avr->cycle_timers.timer; t; t = t->next) {
		if (t->param != twi)
			continue;
		avr_cycle_count_t left = t->when - avr->cycle;
		if (left != 0 && left != 9 * (CPU_HZ / 1000000))
			return; /* not armed by this write */
		unsigned bits = (twcr & TWSTA_BIT) ? 1 : 9;
		unsigned scl = 16 + 2 * avr->data[TWBR_ADDR] * (1u << 2 * (avr->data[TWSR_ADDR] & 3));
		scl *= bus_slow;
		avr_cycle_timer_t fn = t->timer;
		avr_cycle_timer_cancel(avr, fn, twi);
		avr_cycle_timer_register(avr, (avr_cycle_count_t)bits * scl, fn, twi);
		return;
	}
} /* the master just sent SLA+W: the next status is an address one */

/* SDA held low: the master waits for a free bus forever, so no bus operation (START, byte,
 * STOP) ever completes and TWINT stays clear; firmware sees a timeout. */
static void stall(avr_t *avr)
{
	for (avr_cycle_timer_slot_p t = avr->cycle_timers.timer; t; t = t->next)
		if (t->param == twi) {
			avr_cycle_timer_cancel(avr, t->timer, twi);
			return;
		}
}

void twi_fix_bus_slow(unsigned factor)
{
	bus_slow = factor ? factor : 1;
}

void twi_fix_bus_low(int on)
{
	bus_low = on;
	if (on)
		stall(g_avr); /* an operation in flight never ends either */
}

/* 1.6 leaves TWINT set after the firmware writes 1 to it ("sticky"), so a polled master never
 * waits. Runs after simavr's own TWCR handler: clear the flag as the hardware does; the TWI's
 * state timer sets it again when the bus operation completes. */
static void twcr_write(avr_t *avr, avr_io_addr_t addr, uint8_t v, void *p)
{
	(void)addr; (void)p;
	if ((v & TWINT_BIT) && (v & TWEN_BIT))
		avr->data[TWCR_ADDR] &= ~TWINT_BIT;
	if (bus_low)
		stall(avr);
	else
		bus_timing(avr, v);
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
	for (avr_io_t *io = avr->io_port; io; io = io->next)
		if (!strcmp(io->kind, "twi"))
			twi = io;
	avr_register_io_write(avr, TWCR_ADDR, twcr_write, NULL);
	avr_irq_register_notify(avr_io_getirq(avr, AVR_IOCTL_TWI_GETIRQ(0), TWI_IRQ_OUTPUT),
			master_out, NULL);
	avr_irq_register_notify(avr_io_getirq(avr, AVR_IOCTL_TWI_GETIRQ(0), TWI_IRQ_STATUS),
			status_set, avr);
}
