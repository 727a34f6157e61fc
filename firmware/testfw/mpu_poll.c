/* mpu_raw.c built as a polled TWI master (`while (!(TWCR & _BV(TWINT)));`, as in many Arduino
 * libraries): proves the harness's TWINT fix for simavr 1.6. */
#define TWI_POLLED 1
#include "mpu_raw.c"
