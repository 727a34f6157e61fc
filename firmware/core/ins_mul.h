/* ins_mul.h - multiplications for the per-sample path.
 *
 * On the AVR, avr-gcc calls libgcc for every 32-bit product and, once a 16-bit value has
 * been through 32-bit arithmetic, often falls back to the 32x32 routine (~100 cycles with
 * its call and register moves). These do the 8x8 hardware multiplies directly (AVR201's
 * muls16x16_32; 16x32 as seven unsigned multiplies and a sign fix), in one copy each
 * (ins_mul.c: inlined at every use they cost ~1.9 KB of the Uno's flash, which the image
 * does not have). They are called from asm with the operands in fixed registers and only
 * r0 and one scratch register clobbered, so a call site saves nothing around the call:
 * ~27 cycles a product against ~45 through the C calling convention.
 * Elsewhere they are the plain C products (the host build and its tests); tests/unit/
 * test_avr_mul.py checks the AVR routines against exact products in simavr. */
#ifndef INS_MUL_H
#define INS_MUL_H

#include <stdint.h>

#if defined(__AVR__) && defined(__AVR_HAVE_MUL__)

/* a * b, exact */
static inline int32_t ins_mul16(int16_t a, int16_t b)
{
    register int16_t ra __asm__("r18") = a;
    register int16_t rb __asm__("r20") = b;
    register int32_t r __asm__("r22");
    __asm__("call ins_mul16_avr" : "=r"(r) : "r"(ra), "r"(rb) : "r0", "r26");
    return r;
}

/* low 32 bits of m * x (the callers keep the product in range) */
static inline int32_t ins_mul16x32(int16_t m, int32_t x)
{
    register int16_t rm __asm__("r18") = m;
    register int32_t rx __asm__("r20") = x;
    register int32_t r __asm__("r24");
    __asm__("call ins_mul16x32_avr" : "=r"(r) : "r"(rm), "r"(rx) : "r0", "r30");
    return r;
}

/* (x * m) >> 16 for an unsigned 16-bit m, exact (floor) */
static inline int32_t ins_mulhi16x32(uint16_t m, int32_t x)
{
    register uint16_t rm __asm__("r18") = m;
    register int32_t rx __asm__("r20") = x;
    register int32_t r __asm__("r24");
    __asm__("call ins_mulhi16x32_avr" : "=r"(r) : "r"(rm), "r"(rx) : "r0", "r30", "r31");
    return r;
}

#else

static inline int32_t ins_mul16(int16_t a, int16_t b)
{
    return (int32_t)a * b;
}

static inline int32_t ins_mul16x32(int16_t m, int32_t x)
{
    return (int32_t)((uint32_t)(int32_t)m * (uint32_t)x);
}

static inline int32_t ins_mulhi16x32(uint16_t m, int32_t x)
{
    return (int32_t)(((int64_t)x * m) >> 16);
}

#endif

#endif
