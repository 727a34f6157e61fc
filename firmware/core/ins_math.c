/* ins_math.c - see ins_math.h. Written for the ATmega328P: no division instruction, shifts by a
 * variable amount cost a loop, 8x8 hardware multiply. */
#include "ins_math.h"
#include "ins_mul.h"

uint16_t ins_isqrt32(uint32_t x)
{
    uint32_t res = 0;
    uint32_t bit = 1UL << 30;
    while (bit > x)   /* from the top pair of bits that is set */
        bit >>= 2;
    while (bit) {
        if (x >= res + bit) {
            x -= res + bit;
            res = (res >> 1) + bit;
        } else {
            res >>= 1;
        }
        bit >>= 2;
    }
    return (uint16_t)res;
}

uint16_t ins_div_q15(uint16_t num, uint16_t den)
{
    if (num >= den)
        return 32768u;
    /* restoring division, one quotient bit per step: ~10x cheaper than libgcc's 32/32;
     * 16-bit steps while den < 2^15 (r < den, so 2 r fits), 32-bit otherwise */
    uint16_t q = 0;
    if (den < 32768u) {
        uint16_t r = num;
        for (uint8_t i = 0; i < 15; i++) {
            r <<= 1;
            q <<= 1;
            if (r >= den) {
                r -= den;
                q |= 1;
            }
        }
        return q;
    }
    uint32_t r = num;
    for (uint8_t i = 0; i < 15; i++) {
        r <<= 1;
        q <<= 1;
        if (r >= den) {
            r -= den;
            q |= 1;
        }
    }
    return q;
}

/* atan(t) * 32768/pi = t * P(t^2) on [0, 1], P fitted minimax (max fit error 0.12 BAM);
 * coefficients in units of 1/2 BAM so the Horner steps keep one extra bit. Products of
 * 16-bit values (t and t^2 capped at 32767: 3e-5 relative, far under the bound). */
static int16_t atan_q15(uint16_t t)
{
    int16_t t16 = (int16_t)(t > 32767 ? 32767 : t);
    int32_t s32 = (ins_mul16(t16, t16) + (1L << 14)) >> 15;   /* t^2, Q15 */
    int16_t s = (int16_t)(s32 > 32767 ? 32767 : s32);
    int16_t p = 435;                                                  /* 217.42 * 2 */
    p = (int16_t)(-1776 + ((ins_mul16(p, s) + (1L << 14)) >> 15));    /* -888.21 * 2 */
    p = (int16_t)(3758 + ((ins_mul16(p, s) + (1L << 14)) >> 15));     /* 1879.13 * 2 */
    p = (int16_t)(-6890 + ((ins_mul16(p, s) + (1L << 14)) >> 15));    /* -3445.20 * 2 */
    p = (int16_t)(20858 + ((ins_mul16(p, s) + (1L << 14)) >> 15));    /* 10428.98 * 2 */
    return (int16_t)((ins_mul16(p, t16) + (1L << 15)) >> 16);
}

int16_t ins_atan2(int32_t y, int32_t x)
{
    uint32_t ax = x < 0 ? (uint32_t)(-x) : (uint32_t)x;
    uint32_t ay = y < 0 ? (uint32_t)(-y) : (uint32_t)y;
    uint32_t hi = ax > ay ? ax : ay;
    uint32_t lo = ax > ay ? ay : ax;
    if (hi == 0)
        return 0;
    /* scale so that hi uses 15 bits: the Q15 ratio then keeps full precision, and the
     * division runs on 16-bit values */
    while (hi >= 32768UL) {
        hi >>= 1;
        lo >>= 1;
    }
    while (hi < 16384UL) {
        hi <<= 1;
        lo <<= 1;
    }
    int32_t a = atan_q15(ins_div_q15((uint16_t)lo, (uint16_t)hi)); /* 0 .. 8192 */
    if (ay > ax)
        a = 16384 - a;
    if (x < 0)
        a = 32768 - a;
    if (y < 0)
        a = -a;
    return (int16_t)a; /* 32768 wraps to -32768: the same angle */
}
