/* Test firmware that crashes: jumps into erased flash (an invalid opcode for simavr). */
int main(void)
{
	__asm__ volatile("jmp 0x6000");
	return 0;
}
