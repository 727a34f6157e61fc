/* USART0, interrupt driven both ways, with ring buffers. */
#ifndef UART_H
#define UART_H

#include <stdbool.h>
#include <stdint.h>

#define UART_BAUD_DEFAULT 1000000UL

/* 1,000,000 (exact with U2X) or 115200; any other value is refused. */
bool uart_baud_valid(uint32_t baud);
void uart_init(uint32_t baud);

/* Free space in the TX ring, in bytes. */
uint8_t uart_tx_free(void);
/* True once every queued byte has left the shift register. */
bool uart_tx_idle(void);

/* Frames: room for a whole frame of n bytes (n < UART_TX_SIZE) is waited for once (sleeping;
 * never call with interrupts disabled), then its pieces are put into the ring, each returning
 * the CRC-16/MCRF4XX continued over its bytes, and the frame is sent from uart_frame_end(). */
#define UART_TX_SIZE 160
void uart_frame_begin(uint8_t n);
uint16_t uart_frame_put(const uint8_t *p, uint8_t n, uint16_t crc);
void uart_frame_end(void);

/* The TX interrupt held off (bytes wait in the ring) and let go again: for the sample's
 * computation, which telemetry must not delay. The line idles meanwhile (~3k cycles, ~18 byte
 * times at 1 Mbaud, of the 16k of a sample at 1 kHz). */
void uart_tx_hold(void);
void uart_tx_release(void);

/* A received byte is waiting. */
bool uart_rx_ready(void);
/* Next received byte, or -1 if none. */
int16_t uart_read(void);
/* The receiver's interrupt off, the ring emptied: bytes that arrive meanwhile are lost in the
 * USART (data overrun) at no CPU cost. uart_rx_resume() turns it back on. */
void uart_rx_pause(void);
void uart_rx_resume(void);

#endif
