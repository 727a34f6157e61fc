/* Test firmware for the emulated MPU6050's FIFO and DMP: register transfers scripted by the
 * host, a FIFO reader, and a DMP start-up sequence with a synthetic image. Commands on the UART:
 * - 'W' reg n data[n]: burst write; answers 'w' [err].
 * - 'R' reg n: burst read (n <= 200); answers 'r' [err, data[n]].
 * - 'D' start(2) len(2) seed div(2): the start-up sequence of the common DMP libraries, with
 *   `len` bytes of xorshift from `seed` for an image: DEVICE_RESET, wake on the PLL clock,
 *   200 Hz (SMPLRT_DIV 4), DLPF_CFG 3, +-2000 dps, +-2 g; the image written in 16-byte chunks
 *   that never cross a bank, each read back and compared; the FIFO rate divider `div` written
 *   to bank 2 address 0x16 and read back; the program start address; INT_ENABLE FIFO_OFLOW |
 *   DMP_INT; FIFO and DMP reset, the DMP left off (the host enables it, as a sketch does after
 *   setting its offsets). Answers 'd' [chunks that read back wrong, err].
 * - 'S' n: from now on, on each INT edge: INT_STATUS and FIFO_COUNT in an 'I' frame [status,
 *   count H, L], then each whole n-byte record (n <= 64) of the FIFO in a 'P' frame. No more
 *   commands.
 * Big-endian multi-byte fields. I/O and frames: testfw_io.h. */
#include "testfw_io.h"

static volatile uint8_t ints;

ISR(INT0_vect) { ints++; }

static uint8_t rnd; /* the synthetic image: xorshift8 (7, 5, 3) */

static uint8_t next_rnd(void)
{
	rnd ^= rnd << 7;
	rnd ^= rnd >> 5;
	rnd ^= rnd << 3;
	return rnd;
}

static uint8_t w1(uint8_t reg, uint8_t v) { return wr(reg, &v, 1); }

/* Writes n bytes (n <= 16) at a DMP memory address, reads them back: 1 if they differ. */
static uint8_t mem_chunk(uint16_t addr, uint8_t *buf, uint8_t n, uint8_t *err)
{
	uint8_t back[16]; /* one transfer a statement: the operands of | have no order */
	*err |= w1(0x6D, addr >> 8);
	*err |= w1(0x6E, addr & 0xFF);
	*err |= wr(0x6F, buf, n);
	*err |= w1(0x6D, addr >> 8);
	*err |= w1(0x6E, addr & 0xFF);
	*err |= rd(0x6F, back, n);
	for (uint8_t i = 0; i < n; i++)
		if (back[i] != buf[i])
			return 1;
	return 0;
}

static void dmp_start(void)
{
	uint8_t a[7];
	for (uint8_t i = 0; i < 7; i++)
		a[i] = get();
	uint16_t start = a[0] << 8 | a[1], len = a[2] << 8 | a[3];
	rnd = a[4];
	uint8_t cfg[4] = { 4, 3, 0x18, 0x00 }, bad = 0, err = 0;
	err |= w1(0x6B, 0x80);
	err |= w1(0x6B, 0x01);
	err |= wr(0x19, cfg, 4);
	for (uint16_t at = 0; at < len;) {
		uint8_t n = len - at < 16 ? len - at : 16, buf[16];
		if (n > 256 - (at & 0xFF)) /* never across a bank's end */
			n = 256 - (at & 0xFF);
		for (uint8_t i = 0; i < n; i++)
			buf[i] = next_rnd();
		bad += mem_chunk(at, buf, n, &err);
		at += n;
	}
	bad += mem_chunk(0x0216, a + 5, 2, &err);
	uint8_t st[2] = { start >> 8, start & 0xFF };
	err |= wr(0x70, st, 2);
	err |= w1(0x38, 0x12);
	err |= w1(0x6A, 0x4C);
	uint8_t r[2] = { bad, err };
	frame('d', r, 2);
}

static void stream(uint8_t n)
{
	EICRA = _BV(ISC01) | _BV(ISC00); /* INT active high (INT_PIN_CFG 0): rising edge */
	EIFR = _BV(INTF0);
	EIMSK = _BV(INT0);
	uint8_t handled = 0, buf[64];
	if (n > sizeof(buf))
		n = sizeof(buf);
	for (;;) {
		SLEEP_WHILE(ints == handled);
		handled = ints;
		uint8_t s[3];
		rd(0x3A, s, 1);
		rd(0x72, s + 1, 2);
		frame('I', s, 3);
		for (uint16_t count = s[1] << 8 | s[2]; count >= n; count -= n) {
			rd(0x74, buf, n);
			frame('P', buf, n);
		}
	}
}

int main(void)
{
	io_init();
	uint8_t buf[201];
	for (;;) {
		uint8_t cmd = get();
		if (cmd == 'W') {
			uint8_t reg = get(), n = get();
			for (uint8_t i = 0; i < n; i++)
				buf[i] = get();
			buf[0] = wr(reg, buf, n);
			frame('w', buf, 1);
		} else if (cmd == 'R') {
			uint8_t reg = get(), n = get();
			buf[0] = rd(reg, buf + 1, n);
			frame('r', buf, n + 1);
		} else if (cmd == 'D') {
			dmp_start();
		} else if (cmd == 'S') {
			stream(get());
		}
	}
}
