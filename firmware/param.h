/* MAVLink parameter protocol over a table in flash: one entry per tunable. */
#ifndef PARAM_H
#define PARAM_H

#include <stdbool.h>
#include <stdint.h>

/* The table's length (param.c checks it), for sizes known at compile time. */
#define PARAM_COUNT 24
uint8_t param_count(void);
/* CRC of the table's names and types: an EEPROM record written for another table is old. */
uint16_t param_layout(void);

float param_get(uint8_t i);
/* NULL if v is acceptable for parameter i, else why not (a flash string). */
const char *param_check(uint8_t i, float v);
/* Set a checked value without replying or applying: the EEPROM load path. */
void param_store_value(uint8_t i, float v);
/* Reconfigure what depends on the parameters: chip, core, UART. */
void param_apply_all(void);

void param_on_request_list(void);
void param_on_request_read(const char *id, int16_t index);
void param_on_set(const char *id, float value);
/* Stream the pending PARAM_VALUE replies of a list request, as TX room allows. */
void param_poll(void);

#endif
