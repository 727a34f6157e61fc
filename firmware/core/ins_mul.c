/* ins_mul.c - the AVR product routines of ins_mul.h (nothing on other targets).
 * Register use is the contract of ins_mul.h's call sites: operands in r18.. and r20..,
 * result in r22.. (16x16) or r24.. (16x32), r0 and scratch registers clobbered, r1 zero
 * again on return. */
#if defined(__AVR__) && defined(__AVR_HAVE_MUL__)

/* r25:r22 = r19:r18 * r21:r20, signed (AVR201 muls16x16_32); r26 is the zero register */
__asm__(
    "	.section .text.ins_mul16_avr,\"ax\",@progbits\n"
    "	.global ins_mul16_avr\n"
    "ins_mul16_avr:\n"
    "	clr r26\n"
    "	muls r19, r21\n"
    "	movw r24, r0\n"
    "	mul r18, r20\n"
    "	movw r22, r0\n"
    "	mulsu r19, r20\n"
    "	sbc r25, r26\n"
    "	add r23, r0\n"
    "	adc r24, r1\n"
    "	adc r25, r26\n"
    "	mulsu r21, r18\n"
    "	sbc r25, r26\n"
    "	add r23, r0\n"
    "	adc r24, r1\n"
    "	adc r25, r26\n"
    "	clr r1\n"
    "	ret\n"
    "	.text\n");

/* r27:r24 = low 32 bits of r19:r18 (signed) * r23:r20: the unsigned product, then minus
 * x << 16 when m < 0 (the sign extension of m); r30 is the zero register */
__asm__(
    "	.section .text.ins_mul16x32_avr,\"ax\",@progbits\n"
    "	.global ins_mul16x32_avr\n"
    "ins_mul16x32_avr:\n"
    "	clr r30\n"
    "	mul r18, r20\n"
    "	movw r24, r0\n"
    "	mul r19, r21\n"
    "	movw r26, r0\n"
    "	mul r18, r21\n"
    "	add r25, r0\n"
    "	adc r26, r1\n"
    "	adc r27, r30\n"
    "	mul r19, r20\n"
    "	add r25, r0\n"
    "	adc r26, r1\n"
    "	adc r27, r30\n"
    "	mul r18, r22\n"
    "	add r26, r0\n"
    "	adc r27, r1\n"
    "	mul r18, r23\n"
    "	add r27, r0\n"
    "	mul r19, r22\n"
    "	add r27, r0\n"
    "	sbrs r19, 7\n"
    "	rjmp 1f\n"
    "	sub r26, r20\n"
    "	sbc r27, r21\n"
    "1:	clr r1\n"
    "	ret\n"
    "	.text\n");

/* r27:r24 = (r23:r20 (signed) * r19:r18 (unsigned)) >> 16: the 48-bit product's upper four
 * bytes, its second byte kept in r31 for the carries; r30 is the zero register */
__asm__(
    "	.section .text.ins_mulhi16x32_avr,\"ax\",@progbits\n"
    "	.global ins_mulhi16x32_avr\n"
    "ins_mulhi16x32_avr:\n"
    "	clr r30\n"
    "	mul r20, r18\n"
    "	mov r31, r1\n"
    "	mul r21, r19\n"
    "	movw r24, r0\n"
    "	mulsu r23, r19\n"
    "	movw r26, r0\n"
    "	mul r20, r19\n"
    "	add r31, r0\n"
    "	adc r24, r1\n"
    "	adc r25, r30\n"
    "	adc r26, r30\n"
    "	adc r27, r30\n"
    "	mul r21, r18\n"
    "	add r31, r0\n"
    "	adc r24, r1\n"
    "	adc r25, r30\n"
    "	adc r26, r30\n"
    "	adc r27, r30\n"
    "	mul r22, r18\n"
    "	add r24, r0\n"
    "	adc r25, r1\n"
    "	adc r26, r30\n"
    "	adc r27, r30\n"
    "	mul r22, r19\n"
    "	add r25, r0\n"
    "	adc r26, r1\n"
    "	adc r27, r30\n"
    "	mulsu r23, r18\n"
    "	sbc r27, r30\n"
    "	add r25, r0\n"
    "	adc r26, r1\n"
    "	adc r27, r30\n"
    "	clr r1\n"
    "	ret\n"
    "	.text\n");

#endif
