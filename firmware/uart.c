#include "uart.h"

#include "clock.h"

#include <avr/interrupt.h>
#include <avr/io.h>
#include <string.h>

/* TX ring (UART_TX_SIZE): a 1 kHz RIG_SAMPLE stream plus the 10 Hz messages averages ~65
 * bytes/ms against ~100 bytes/ms of line, in bursts of up to ~110 bytes; 160 bytes (not 256:
 * SRAM) hold that. */
uint8_t uart_tx_buf[UART_TX_SIZE] __attribute__((used));
volatile uint8_t uart_tx_head __attribute__((used));
/* The ring's read index, in an I/O register: the UDRE interrupt reads and writes it with
 * in/out (a cycle each, against two for lds/sts), at ~70 bytes a millisecond. */
#define uart_tx_tail GPIOR1

/* RX holds two RIG_INJECT frames: the loop parses one message per turn between samples. Used
 * by name in the RX interrupt's assembly. */
#define UART_RX_SIZE 64
uint8_t uart_rx_buf[UART_RX_SIZE] __attribute__((used));
volatile uint8_t uart_rx_head __attribute__((used)), uart_rx_tail __attribute__((used));

bool uart_baud_valid(uint32_t baud)
{
	return baud == 1000000UL || baud == 115200UL;
}

void uart_init(uint32_t baud)
{
	UCSR0B = 0;
	UCSR0A = _BV(U2X0);
	/* U2X: UBRR = F_CPU / (8 * baud) - 1; 1 Mbaud is exact, 115200 is 16 (2.1 %). */
	UBRR0 = baud == 115200UL ? 16 : 1;
	UCSR0C = _BV(UCSZ01) | _BV(UCSZ00);
	UCSR0B = _BV(RXEN0) | _BV(TXEN0) | _BV(RXCIE0);
	if (uart_tx_head != uart_tx_tail)
		UCSR0B |= _BV(UDRIE0);
}

static uint8_t uart_tx_room(uint8_t head)
{
	int16_t n = (int16_t)uart_tx_tail - head - 1;
	return (uint8_t)(n < 0 ? n + UART_TX_SIZE : n);
}

uint8_t uart_tx_free(void)
{
	return uart_tx_room(uart_tx_head);
}

bool uart_tx_idle(void)
{
	return uart_tx_head == uart_tx_tail && (UCSR0A & _BV(TXC0));
}

static uint8_t uart_frame_head;   /* where the frame being put goes on */

void uart_frame_begin(uint8_t n)
{
	cli();
	while (uart_tx_room(uart_tx_head) < n) {
		clock_sleep();   /* the UDRE interrupt frees a byte and wakes us */
		cli();
	}
	sei();
	uart_frame_head = uart_tx_head;
}

/* k > 0 bytes from p to d, CRC step on the way: 24 cycles a byte (the compiler's loop took 32,
 * and the CRC then copy before it 30 with the calls). The CRC is crc16.h's. */
static uint16_t uart_put_run(uint8_t *d, const uint8_t *p, uint8_t k, uint16_t crc)
{
	uint8_t c;
	__asm__ volatile(
		"1:	ld %[c], X+\n"
		"	st Z+, %[c]\n"
		"	eor %A[crc], %[c]\n"
		"	mov __tmp_reg__, %A[crc]\n"
		"	swap %A[crc]\n"
		"	andi %A[crc], 0xf0\n"
		"	eor %A[crc], __tmp_reg__\n"
		"	mov __tmp_reg__, %B[crc]\n"
		"	mov %B[crc], %A[crc]\n"
		"	swap %A[crc]\n"
		"	andi %A[crc], 0x0f\n"
		"	eor __tmp_reg__, %A[crc]\n"
		"	lsr %A[crc]\n"
		"	eor %B[crc], %A[crc]\n"
		"	eor %A[crc], %B[crc]\n"
		"	lsl %A[crc]\n"
		"	lsl %A[crc]\n"
		"	lsl %A[crc]\n"
		"	eor %A[crc], __tmp_reg__\n"
		"	dec %[k]\n"
		"	brne 1b\n"
		: [crc] "+d"(crc), [k] "+r"(k), "+x"(p), "+z"(d), [c] "=&r"(c)
		:
		: "r0", "memory");
	return crc;
}

uint16_t uart_frame_put(const uint8_t *p, uint8_t n, uint16_t crc)
{
	/* up to the end of the ring, then from its start: no wrap test per byte */
	uint8_t h = uart_frame_head;
	uint8_t first = UART_TX_SIZE - h;
	if (first > n)
		first = n;
	if (first)
		crc = uart_put_run(uart_tx_buf + h, p, first, crc);
	if (n - first)
		crc = uart_put_run(uart_tx_buf, p + first, n - first, crc);
	h += n;
	if (h >= UART_TX_SIZE)
		h -= UART_TX_SIZE;
	uart_frame_head = h;
	return crc;
}

void uart_tx_hold(void)
{
	UCSR0B &= ~_BV(UDRIE0);   /* an interrupt clearing it meanwhile clears it too */
}

void uart_tx_release(void)
{
	if (uart_tx_head != uart_tx_tail)
		UCSR0B |= _BV(UDRIE0);
}

void uart_frame_end(void)
{
	uart_tx_head = uart_frame_head;
	UCSR0A = _BV(U2X0) | _BV(TXC0);   /* clear TXC: bytes are pending again */
	UCSR0B |= _BV(UDRIE0);            /* the ISR only ever clears this bit: no race */
}

/* One byte per interrupt, every 10 us at 1 Mbaud: at 70 bytes a millisecond this ISR is the
 * biggest single CPU load of the 1 kHz loop, so it is written to save every cycle (the C
 * version pushes r0/r1 and more registers: 58 cycles against 41 here). */
ISR(USART_UDRE_vect, ISR_NAKED)
{
	__asm__ volatile(
		"	push r24\n"
		"	in r24, __SREG__\n"
		"	push r24\n"
		"	push r30\n"
		"	push r31\n"
		CLOCK_WAKE_ASM("r24", "r30")
		"	in r30, %[tail]\n"
		"	ldi r31, 0\n"
		"	subi r30, lo8(-(uart_tx_buf))\n"
		"	sbci r31, hi8(-(uart_tx_buf))\n"
		"	ld r24, Z\n"
		"	sts %[udr], r24\n"
		"	in r24, %[tail]\n"
		"	inc r24\n"
		"	cpi r24, %[size]\n"
		"	brne 3f\n"
		"	clr r24\n"
		"3:	out %[tail], r24\n"
		"	lds r30, uart_tx_head\n"
		"	cpse r24, r30\n"
		"	rjmp 2f\n"
		"	lds r24, %[ucsrb]\n"   /* ring empty: no more UDRE interrupts */
		"	andi r24, %[noudrie]\n"
		"	sts %[ucsrb], r24\n"
		"2:	pop r31\n"
		"	pop r30\n"
		"	pop r24\n"
		"	out __SREG__, r24\n"
		"	pop r24\n"
		"	reti\n"
		:
		: [udr] "i"(_SFR_MEM_ADDR(UDR0)), [ucsrb] "i"(_SFR_MEM_ADDR(UCSR0B)),
		  [noudrie] "i"(0xFF & ~_BV(UDRIE0)), [size] "i"(UART_TX_SIZE),
		  [tail] "I"(_SFR_IO_ADDR(uart_tx_tail)),
		  CLOCK_WAKE_OPERANDS(9));   /* push, in, push, push, push */
}

/* One byte per interrupt, up to one every 10 us (a host's injections at 1 kHz are ~30 bytes a
 * sample): in assembly, like the TX one. Full, the byte is dropped, uncounted (a flood drops
 * most of its bytes here, and lost injections show as gaps in their sample index). */
ISR(USART_RX_vect, ISR_NAKED)
{
	__asm__ volatile(
		CLOCK_WAKE_SAVE_ASM
		"	push r30\n"
		"	push r31\n"
		"	lds r25, %[udr]\n"
		"	lds r30, uart_rx_head\n"
		"	mov r24, r30\n"
		"	inc r24\n"
		"	andi r24, %[mask]\n"
		"	lds r31, uart_rx_tail\n"
		"	cp r24, r31\n"
		"	breq 1f\n"
		"	ldi r31, 0\n"
		"	subi r30, lo8(-(uart_rx_buf))\n"
		"	sbci r31, hi8(-(uart_rx_buf))\n"
		"	st Z, r25\n"
		"	sts uart_rx_head, r24\n"
		"	lds r24, clock_events\n"
		"	ori r24, %[ev]\n"
		"	sts clock_events, r24\n"
		"1:	pop r31\n"
		"	pop r30\n"
		CLOCK_WAKE_RESTORE_ASM
		"	reti\n"
		:
		: [udr] "i"(_SFR_MEM_ADDR(UDR0)), [mask] "i"(UART_RX_SIZE - 1),
		  [ev] "i"(CLOCK_EV_RX),
		  CLOCK_WAKE_OPERANDS(CLOCK_WAKE_SAVED));
}

bool uart_rx_ready(void)
{
	return uart_rx_tail != uart_rx_head;
}

/* With interrupts off: the UDRE interrupt may clear UDRIE0 in the same register between our
 * read and write, and the write would set it again on an empty ring. */
void uart_rx_pause(void)
{
	cli();
	UCSR0B &= ~_BV(RXCIE0);
	sei();
	uart_rx_tail = uart_rx_head;
}

void uart_rx_resume(void)
{
	while (UCSR0A & _BV(RXC0))
		(void)UDR0;   /* what the USART holds is from the pause: a byte cut short */
	cli();
	UCSR0B |= _BV(RXCIE0);
	sei();
}

int16_t uart_read(void)
{
	uint8_t t = uart_rx_tail;
	if (t == uart_rx_head)
		return -1;
	uint8_t c = uart_rx_buf[t];
	uart_rx_tail = (t + 1) & (UART_RX_SIZE - 1);
	return c;
}
