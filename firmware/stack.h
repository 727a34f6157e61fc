/* Painted stack: SRAM between the end of .bss and the stack is filled with a pattern before
 * main(); the bytes still holding it were never touched. */
#ifndef STACK_H
#define STACK_H

#include <stdint.h>

/* Bytes above .bss never written since boot: the worst-case free SRAM so far. */
uint16_t stack_free(void);

#endif
