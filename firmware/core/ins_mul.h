/* ins_mul.h - multiplications for the per-sample path.
 *
 * On the AVR, avr-gcc calls libgcc for every 32-bit product and, once a 16-bit value has
 * been through 32-bit arithmetic, often falls back to the 32x32 routine (~100 cycles with
 * its call and register moves). These inline versions do the 8x8 hardware multiplies
 * directly (AVR201's muls16x16_32; 16x32 as seven unsigned multiplies and a sign fix).
 * Elsewhere they are the plain C products (the host build and its tests); the AVR versions
 * were checked against avr-gcc's products in simavr on 20,000 random and all extreme
 * operand pairs. */
#ifndef INS_MUL_H
#define INS_MUL_H

#include <stdint.h>

/* Out of line, one copy each: inlined at every use they cost ~1.9 KB of the Uno's flash, which
 * the image does not have; the call and its register moves cost ~10-20 cycles a product. */
#define INS_INLINE static __attribute__((noinline, unused))

/* a * b, exact */
INS_INLINE int32_t ins_mul16(int16_t a, int16_t b)
{
#if defined(__AVR__) && defined(__AVR_HAVE_MUL__)
    int32_t r;
    uint8_t z;
    __asm__("clr  %[z]          \n\t"
            "muls %B[a], %B[b]  \n\t"
            "movw %C[r], r0     \n\t"
            "mul  %A[a], %A[b]  \n\t"
            "movw %A[r], r0     \n\t"
            "mulsu %B[a], %A[b] \n\t"
            "sbc  %D[r], %[z]   \n\t"
            "add  %B[r], r0     \n\t"
            "adc  %C[r], r1     \n\t"
            "adc  %D[r], %[z]   \n\t"
            "mulsu %B[b], %A[a] \n\t"
            "sbc  %D[r], %[z]   \n\t"
            "add  %B[r], r0     \n\t"
            "adc  %C[r], r1     \n\t"
            "adc  %D[r], %[z]   \n\t"
            "clr  r1            \n\t"
            : [r] "=&r"(r), [z] "=&r"(z)
            : [a] "a"(a), [b] "a"(b));
    return r;
#else
    return (int32_t)a * b;
/* ins_mul16 as a call: for code outside the per-sample stages, where flash counts more */
int32_t ins_mul16_call(int16_t a, int16_t b);

#endif
}

/* low 32 bits of m * x (the callers keep the product in range) */
INS_INLINE int32_t ins_mul16x32(int16_t m, int32_t x)
{
#if defined(__AVR__) && defined(__AVR_HAVE_MUL__)
    int32_t r;
    uint8_t z;
    /* (uint16)m * x, then minus x << 16 when m < 0 (sign extension of m) */
    __asm__("clr  %[z]          \n\t"
            "mul  %A[m], %A[x]  \n\t"
            "movw %A[r], r0     \n\t"
            "mul  %B[m], %B[x]  \n\t"
            "movw %C[r], r0     \n\t"
            "mul  %A[m], %B[x]  \n\t"
            "add  %B[r], r0     \n\t"
            "adc  %C[r], r1     \n\t"
            "adc  %D[r], %[z]   \n\t"
            "mul  %B[m], %A[x]  \n\t"
            "add  %B[r], r0     \n\t"
            "adc  %C[r], r1     \n\t"
            "adc  %D[r], %[z]   \n\t"
            "mul  %A[m], %C[x]  \n\t"
            "add  %C[r], r0     \n\t"
            "adc  %D[r], r1     \n\t"
            "mul  %A[m], %D[x]  \n\t"
            "add  %D[r], r0     \n\t"
            "mul  %B[m], %C[x]  \n\t"
            "add  %D[r], r0     \n\t"
            "sbrs %B[m], 7      \n\t"
            "rjmp 1f            \n\t"
            "sub  %C[r], %A[x]  \n\t"
            "sbc  %D[r], %B[x]  \n\t"
            "1:                 \n\t"
            "clr  r1            \n\t"
            : [r] "=&r"(r), [z] "=&r"(z)
            : [m] "r"(m), [x] "r"(x));
    return r;
#else
    return (int32_t)((uint32_t)(int32_t)m * (uint32_t)x);
/* ins_mul16 as a call: for code outside the per-sample stages, where flash counts more */
int32_t ins_mul16_call(int16_t a, int16_t b);

#endif
}

/* ins_mul16 as a call: for code outside the per-sample stages, where flash counts more */
int32_t ins_mul16_call(int16_t a, int16_t b);

#endif
