/* Fault injection (issue 10): `F` records from the stimulus switch faults of the emulated
 * sensor, the UART link and the board. Ids and value meanings are rig/sim/faults.py's; a value
 * of 0 clears a lasting fault. Every random choice comes from a PRNG seeded by the record
 * (id, value, cycle), so a faulted run is as deterministic as a clean one. */
#include <math.h>
#include <string.h>
#include <simavr/avr_eeprom.h>
#include <simavr/sim_io.h>
#include "harness.h"

#define MCUSR_ADDR 0x54
#define EEPROM_SIZE 1024

static mpu6050_t *chip;
static double shock_g;   /* added to each accel axis before the DLPF (g): a shock is physical */
static double temp_step; /* added to the die temperature (degrees C) */
static int reset_pending; /* MCUSR bit of a reset due at the next instruction boundary */

/* splitmix64: small, and good enough for choosing bits and bytes. */
static uint64_t mix(uint64_t *s)
{
	uint64_t z = (*s += 0x9E3779B97F4A7C15ull);
	z = (z ^ (z >> 30)) * 0xBF58476D1CE4E5B9ull;
	z = (z ^ (z >> 27)) * 0x94D049BB133111EBull;
	return z ^ (z >> 31);
}

static double uniform(uint64_t *s) { return (mix(s) >> 11) * 0x1.0p-53; }

static uint64_t seed_of(uint8_t id, double value, avr_cycle_count_t at)
{
	uint64_t bits;
	memcpy(&bits, &value, sizeof(bits));
	uint64_t s = bits ^ ((uint64_t)id << 56) ^ at;
	mix(&s);
	return s;
}

void faults_attach(mpu6050_t *p) { chip = p; }

void faults_physical(mpu6050_input_t *in)
{
	double shock = shock_g * 9.80665;
	for (int i = 0; i < 3; i++)
		in->a[i] += shock;
	in->t += temp_step;
}

/* Link faults on firmware -> host bytes. */
static double ber, drop_p;   /* per bit, per byte */
static uint64_t ber_rng, drop_rng;
static uint64_t ber_skip;    /* good bits before the next flipped one (geometric gaps) */

static uint64_t next_error_gap(void)
{
	if (ber >= 1)
		return 0;
	return (uint64_t)floor(log(1 - uniform(&ber_rng)) / log1p(-ber));
}

int faults_tx(uint8_t *b)
{
	if (drop_p > 0 && uniform(&drop_rng) < drop_p)
		return 0;
	if (ber > 0) {
		unsigned bit = 0; /* the byte's bits from here on are still to be decided */
		while (ber_skip < 8 - bit) {
			bit += ber_skip;
			*b ^= 1u << bit++;
			ber_skip = next_error_gap();
		}
		ber_skip -= 8 - bit;
	}
	return 1;
}

/* Flips one bit in each of n bytes of the EEPROM the firmware will read, among the bytes it
 * has written (not erased): corruption of its records, not of empty cells. */
static void corrupt_eeprom(unsigned n, uint64_t *rng)
{
	avr_eeprom_desc_t d = { .offset = 0, .size = EEPROM_SIZE };
	avr_ioctl(g_avr, AVR_IOCTL_EEPROM_GET, &d); /* ee NULL: a pointer to simavr's copy */
	if (!d.ee)
		return;
	unsigned used[EEPROM_SIZE], k = 0;
	for (unsigned i = 0; i < EEPROM_SIZE; i++)
		if (d.ee[i] != 0xFF)
			used[k++] = i;
	for (unsigned j = 0; j < n; j++) {
		unsigned at = k ? used[mix(rng) % k] : mix(rng) % EEPROM_SIZE;
		unsigned bit = mix(rng) % 8;
		d.ee[at] ^= 1u << bit;
		event("eeprom-flip %u %u", at, bit);
	}
}

int faults_apply(uint8_t id, double value, avr_cycle_count_t at)
{
	uint64_t rng = seed_of(id, value, at);
	int on = value != 0;
	switch (id) {
	case FAULT_NACK: chip->nack = on; break;
	case FAULT_STUCK: chip->stuck = on; break;
	case FAULT_BUS_LOW: twi_fix_bus_low(on); break;
	case FAULT_BUS_SLOW:
		if (value != 0 && (value < 1 || value > 100 || value != floor(value)))
			return 0;
		twi_fix_bus_slow((unsigned)value);
		break;
	case FAULT_INT_STOP: chip->int_stop = on; break;
	case FAULT_WHO_AM_I:
		if (value < 0 || value > 255 || value != floor(value))
			return 0;
		mpu6050_set_who_am_i(chip, (uint8_t)value);
		break;
	case FAULT_SATURATE: shock_g = value; break;
	case FAULT_TEMP_STEP: temp_step = value; break;
	case FAULT_BIT_ERRORS:
		if (value < 0 || value > 1)
			return 0;
		ber = value;
		ber_rng = rng;
		ber_skip = on ? next_error_gap() : 0;
		break;
	case FAULT_DROP_BYTES:
		if (value < 0 || value > 1)
			return 0;
		drop_p = value;
		drop_rng = rng;
		break;
	case FAULT_GARBAGE:
	case FAULT_FLOOD: {
		if (value < 0 || value > 1e6)
			return 0;
		size_t n = (size_t)value;
		uint8_t junk[4096];
		for (size_t done = 0; done < n;) {
			size_t c = n - done < sizeof(junk) ? n - done : sizeof(junk);
			for (size_t i = 0; i < c; i++)
				junk[i] = (uint8_t)mix(&rng);
			if (id == FAULT_GARBAGE)
				uart_inject_tx(junk, c);
			else
				uart_queue_rx(junk, c);
			done += c;
		}
		break;
	}
	case FAULT_WDT_RESET: reset_pending = 0x08; g_attention = 1; break;   /* WDRF */
	case FAULT_EXT_RESET: reset_pending = 0x02; g_attention = 1; break;   /* EXTRF */
	case FAULT_BROWNOUT: reset_pending = 0x04; g_attention = 1; break;    /* BORF */
	case FAULT_EEPROM_CORRUPT:
		if (value < 0 || value > EEPROM_SIZE)
			return 0;
		corrupt_eeprom(value ? (unsigned)value : 1, &rng);
		break;
	default:
		return 0;
	}
	event("fault %llu %u %.17g", (unsigned long long)at, id, value);
	return 1;
}

/* Resets are requested from inside a cycle timer (the stimulus is read there) and carried out
 * here, between instructions, as the reset button is: avr_reset inside a timer would free the
 * timer being run. */
void faults_poll(void)
{
	if (!reset_pending)
		return;
	uint8_t cause = reset_pending;
	reset_pending = 0;
	avr_reset(g_avr);
	g_avr->data[MCUSR_ADDR] |= cause;
}
