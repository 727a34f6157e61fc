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

/* Queue bytes; sleeps while the ring is full. Never call with interrupts disabled. */
void uart_write(const uint8_t *buf, uint16_t len);

/* A received byte is waiting. */
bool uart_rx_ready(void);
/* Next received byte, or -1 if none. */
int16_t uart_read(void);

#endif
