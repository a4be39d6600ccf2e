/* Reset and vector table of the STM32F405/407 image: copy .data, zero .bss, enable the FPU
 * (CP10/CP11 full access in CPACR) before any float instruction, run main. SysTick is vector
 * 15; the peripheral interrupts are not used (the node polls). board_exit ends a QEMU test run
 * through semihosting; on a board without a debugger it stops in a loop (the IWDG then resets). */
#include <stdint.h>

extern uint32_t _sidata, _sdata, _edata, _sbss, _ebss, _estack;
extern int main(void);
void Reset_Handler(void);
void Default_Handler(void);
void SysTick_Handler(void);
void board_exit(int code);

#define CPACR (*(volatile uint32_t *)0xE000ED88u)

void board_exit(int code)
{
#ifdef FW_QEMU
    uint32_t block[2] = {0x20026u /* ADP_Stopped_ApplicationExit */, (uint32_t)code};
    register int r0 __asm__("r0") = 0x20; /* SYS_EXIT_EXTENDED */
    register void *r1 __asm__("r1") = block;
    __asm__ volatile("bkpt 0xAB" : "+r"(r0) : "r"(r1) : "memory");
#else
    (void)code;
#endif
    for (;;) {
    }
}

void Reset_Handler(void)
{
    uint32_t *src = &_sidata, *dst = &_sdata;
    while (dst < &_edata) {
        *dst++ = *src++;
    }
    for (dst = &_sbss; dst < &_ebss;) {
        *dst++ = 0u;
    }
    CPACR |= (0xFu << 20);
    __asm__ volatile("dsb\n isb" ::: "memory");
    board_exit(main());
}

void Default_Handler(void)
{
    board_exit(99); /* a fault: HardFault, MemManage, BusFault, UsageFault */
}

__attribute__((section(".vectors"), used)) static void (*const vectors[16])(void) = {
    (void (*)(void))(&_estack), Reset_Handler, Default_Handler, Default_Handler,
    Default_Handler, Default_Handler, Default_Handler, 0, 0, 0, 0, Default_Handler,
    Default_Handler, 0, Default_Handler, SysTick_Handler,
};
