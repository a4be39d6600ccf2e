/* Reset and vector table of the MPS2-AN386 image: copy .data, zero .bss, enable the FPU
 * (CP10/CP11 full access in CPACR) before any float instruction, set up semihosting, run main
 * and report its return value as the exit code (semihosting SYS_EXIT_EXTENDED). */
#include <stdint.h>

extern uint32_t _sidata, _sdata, _edata, _sbss, _ebss, _estack;
extern int main(void);
extern void initialise_monitor_handles(void);
extern void __libc_init_array(void);
void Reset_Handler(void);
void Default_Handler(void);
void board_exit(int code);
void _init(void);
void _fini(void);

#define CPACR (*(volatile uint32_t *)0xE000ED88u)

static int semihost(int op, void *arg)
{
    register int r0 __asm__("r0") = op;
    register void *r1 __asm__("r1") = arg;
    __asm__ volatile("bkpt 0xAB" : "+r"(r0) : "r"(r1) : "memory");
    return r0;
}

void board_exit(int code)
{
    uint32_t block[2] = {0x20026u /* ADP_Stopped_ApplicationExit */, (uint32_t)code};
    (void)semihost(0x20 /* SYS_EXIT_EXTENDED */, block);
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
    CPACR |= (0xFu << 20); /* CP10, CP11: full access */
    __asm__ volatile("dsb\n isb" ::: "memory");
    initialise_monitor_handles();
    __libc_init_array();
    board_exit(main());
}

void _init(void) {}
void _fini(void) {}

void Default_Handler(void)
{
    board_exit(99); /* a fault: HardFault, MemManage, BusFault, UsageFault */
}

__attribute__((section(".vectors"), used)) static void (*const vectors[16])(void) = {
    (void (*)(void))(&_estack), Reset_Handler, Default_Handler, Default_Handler,
    Default_Handler, Default_Handler, Default_Handler, 0, 0, 0, 0, Default_Handler,
    Default_Handler, 0, Default_Handler, Default_Handler,
};
