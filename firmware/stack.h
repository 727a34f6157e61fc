/* Painted stack: SRAM between the end of .bss and the stack is filled with a pattern before
 * main(); the bytes still holding it were never touched. */
#ifndef STACK_H
#define STACK_H

#include <stdint.h>

/* Bytes above .bss never written since boot: the worst-case free SRAM so far. A full scan
 * (boot info). */
uint16_t stack_free(void);

/* The same, from a scan done a few bytes per stack_poll() call, once per 4 ms tick (a full
 * scan of ~300 bytes would cost the 1 kHz loop a sample); 0xFFFF until the first scan
 * completes. */
uint16_t stack_free_last(void);
void stack_poll(void);

#endif
