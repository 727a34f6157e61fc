/* ins_math.h - fast integer approximations for the per-sample path, each with a tested bound.
 * Angles are binary angles (BAM16): 32768 units = pi rad, so int16 wraps like the circle. */
#ifndef INS_MATH_H
#define INS_MATH_H

#include <stdint.h>

#define INS_BAM_PI 32768L

/* floor(sqrt(x)), exact. */
uint16_t ins_isqrt32(uint32_t x);

/* floor(num * 2^15 / den) for 0 <= num <= den, den > 0; 32768 when num == den. Exact. */
uint16_t ins_div_q15(uint16_t num, uint16_t den);

/* atan2(y, x) in BAM16, error at most 2 units (1.9e-4 rad) against the exact angle,
 * for any y, x with |y|, |x| < 2^30 (0 when both are 0). */
int16_t ins_atan2(int32_t y, int32_t x);

/* v >> n (arithmetic) for a run-time n: whole bytes first, avr-gcc's bit loop only for the
 * rest (a plain variable shift loops n times over four registers). */
static inline int32_t ins_shr32(int32_t v, uint8_t n)
{
    if (n >= 16) {
        v >>= 16;
        n -= 16;
    }
    if (n >= 8) {
        v >>= 8;
        n -= 8;
    }
    return v >> n;
}

#endif
