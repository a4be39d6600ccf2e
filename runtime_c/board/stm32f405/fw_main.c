/* The controller node on an STM32F405/407 board (STM32F4DISCOVERY, Netduino Plus 2, a custom
 * board with an 8 MHz crystal): nav_node over bxCAN1 (PB8 = CAN1_RX, PB9 = CAN1_TX, AF9) at
 * 500 kbit/s through a CAN transceiver; SysTick at 1 kHz closes the sync window FW_WINDOW_MS
 * after each SYNC, as the SocketCAN program does; the independent watchdog (IWDG, about 250 ms)
 * is refreshed on each pass of the main loop; USART1 (PA9 = TX, 115200 8N1) prints the boot
 * report and a status line every second. Register facts: RM0090 (RCC, FLASH, PWR, GPIO, USART,
 * IWDG, bxCAN) and the Cortex-M4 SysTick. No heap; the node state is the one static below.
 *
 * Built with FW_QEMU (tools.firmware, QEMU -M netduinoplus2, which models no bxCAN and no RCC):
 * the image prints its boot report and exits through semihosting. */
#include <stdint.h>

#include "nav_bxcan.h"
#include "nav_node.h"
#include "nav_params.h"

#define REG(addr) (*(volatile uint32_t *)(addr))
#define RCC_CR REG(0x40023800u)
#define RCC_PLLCFGR REG(0x40023804u)
#define RCC_CFGR REG(0x40023808u)
#define RCC_AHB1ENR REG(0x40023830u)
#define RCC_APB1ENR REG(0x40023840u)
#define RCC_APB2ENR REG(0x40023844u)
#define FLASH_ACR REG(0x40023C00u)
#define PWR_CR REG(0x40007000u)
#define GPIOA_MODER REG(0x40020000u)
#define GPIOA_AFRH REG(0x40020024u)
#define GPIOB_MODER REG(0x40020400u)
#define GPIOB_AFRH REG(0x40020424u)
#define USART1_SR REG(0x40011000u)
#define USART1_DR REG(0x40011004u)
#define USART1_BRR REG(0x40011008u)
#define USART1_CR1 REG(0x4001100Cu)
#define IWDG_KR REG(0x40003000u)
#define IWDG_PR REG(0x40003004u)
#define IWDG_RLR REG(0x40003008u)
#define SYST_CSR REG(0xE000E010u)
#define SYST_RVR REG(0xE000E014u)
#define SYST_CVR REG(0xE000E018u)
#define CAN1 ((nav_bxcan_regs_t *)0x40006400u)

#ifndef FW_WINDOW_MS
#define FW_WINDOW_MS 20u /* the sync window after SYNC, ms */
#endif
#if FW_WINDOW_MS < 1u || FW_WINDOW_MS > 90u
#error "FW_WINDOW_MS must be in 1..90 (the control period is 100 ms)"
#endif
#define CLOCK_POLLS 200000u /* RCC ready-flag reads before a clock source counts as failed */

void board_exit(int code);
void SysTick_Handler(void);

static nav_node_t node;
static nav_bxcan_t can;
static volatile uint32_t ms;

void SysTick_Handler(void) { ms++; }

static int wait_set(volatile uint32_t *reg, uint32_t mask, uint32_t want)
{
    uint32_t i;
    for (i = 0u; i < CLOCK_POLLS; ++i) {
        if ((*reg & mask) == want) {
            return 1;
        }
    }
    return 0;
}

typedef struct clocks {
    uint32_t core, apb1, apb2; /* Hz */
} clocks_t;

/* HSE 8 MHz -> PLL (M 8, N 336, P 2, Q 7): 168 MHz core, APB1 42 MHz, APB2 84 MHz. When the
   crystal or the PLL does not start, everything stays on HSI at 16 MHz. */
static clocks_t clock_init(void)
{
    const clocks_t hsi = {16000000u, 16000000u, 16000000u}, pll = {168000000u, 42000000u, 84000000u};
    RCC_APB1ENR |= 1u << 28; /* PWR */
    PWR_CR |= 1u << 14;      /* voltage scale 1, for 168 MHz */
    RCC_CR |= 1u << 16;      /* HSEON */
    if (!wait_set(&RCC_CR, 1u << 17, 1u << 17)) {
        return hsi;
    }
    RCC_PLLCFGR = (1u << 22) | (7u << 24) | (0u << 16) | (336u << 6) | 8u;
    RCC_CR |= 1u << 24; /* PLLON */
    if (!wait_set(&RCC_CR, 1u << 25, 1u << 25)) {
        return hsi;
    }
    FLASH_ACR = (1u << 10) | (1u << 9) | (1u << 8) | 5u; /* caches, prefetch, 5 wait states */
    RCC_CFGR = (RCC_CFGR & ~0xFCF3u) | (4u << 13) | (5u << 10) | 2u; /* APB2 /2, APB1 /4, PLL */
    if (!wait_set(&RCC_CFGR, 0xCu, 0x8u)) {
        RCC_CFGR &= ~0xFCF3u; /* back to HSI, undivided */
        return hsi;
    }
    return pll;
}

static void uart_init(uint32_t pclk2)
{
    RCC_AHB1ENR |= 1u << 0; /* GPIOA */
    RCC_APB2ENR |= 1u << 4; /* USART1 */
    GPIOA_MODER = (GPIOA_MODER & ~(0xFu << 18)) | (0xAu << 18); /* PA9, PA10: alternate */
    GPIOA_AFRH = (GPIOA_AFRH & ~0xFF0u) | (7u << 4) | (7u << 8);  /* AF7 */
    USART1_BRR = (pclk2 + 57600u) / 115200u;
    USART1_CR1 = (1u << 13) | (1u << 3) | (1u << 2); /* UE, TE, RE */
}

static void uart_puts(const char *s)
{
    while (*s != '\0') {
        uint32_t i;
        for (i = 0u; i < 100000u && (USART1_SR & (1u << 7)) == 0u; ++i) { /* TXE, bounded */
        }
        USART1_DR = (uint32_t)(uint8_t)*s++;
    }
}

static void uart_dec(uint32_t v)
{
    char buf[11];
    int i = 10;
    buf[i] = '\0';
    do {
        buf[--i] = (char)('0' + (char)(v % 10u));
        v /= 10u;
    } while (v != 0u && i > 0);
    uart_puts(&buf[i]);
}

static void report(const char *what, uint32_t value)
{
    uart_puts(what);
    uart_dec(value);
    uart_puts("\r\n");
}

static nav_status_t can_init(uint32_t apb1_hz)
{
#ifdef FW_MOTOR_CIA402
    static const uint16_t ids[] = {0x080u, 0x201u, 0x202u, 0x301u, 0x302u, FW_CIA402_IDS};
#else
    static const uint16_t ids[] = {0x080u, 0x181u, 0x182u, 0x201u, 0x202u, 0x301u, 0x302u};
#endif
    nav_bxcan_timing_t t = {6u, 11u, 2u, 1u}; /* 42 MHz / (6 (1 + 11 + 2)) = 500 kbit/s */
    if (apb1_hz == 16000000u) {
        t.brp = 2u; /* HSI: 16 MHz / (2 (1 + 13 + 2)) = 500 kbit/s */
        t.ts1 = 13u;
    }
    RCC_AHB1ENR |= 1u << 1;  /* GPIOB */
    RCC_APB1ENR |= 1u << 25; /* CAN1 */
    GPIOB_MODER = (GPIOB_MODER & ~(0xFu << 16)) | (0xAu << 16); /* PB8, PB9: alternate */
    GPIOB_AFRH = (GPIOB_AFRH & ~0xFFu) | 9u | (9u << 4);        /* AF9 */
    return nav_bxcan_init(&can, CAN1, &t, ids, (uint32_t)(sizeof(ids) / sizeof(ids[0])));
}

static void iwdg_init(void)
{
    IWDG_KR = 0xCCCCu; /* start (it cannot be stopped) */
    IWDG_KR = 0x5555u; /* unlock PR and RLR */
    IWDG_PR = 1u;      /* LSI (about 32 kHz) / 8 */
    IWDG_RLR = 1000u;  /* about 250 ms */
    IWDG_KR = 0xAAAAu;
}

int main(void)
{
    nav_node_params_t params = {0};
    nav_can_frame_t f, out[NAV_NODE_MAX_TX];
    uint32_t deadline = 0u, armed = 0u, next_status = 1000u;
    nav_status_t can_status;
    const clocks_t clk = clock_init();
    uart_init(clk.apb2);
    SYST_RVR = clk.core / 1000u - 1u; /* 1 ms */
    SYST_CVR = 0u;
    SYST_CSR = 7u; /* core clock, interrupt, enable */
    uart_puts("blurnav node, stm32f405\r\n");
    report("clock core Hz: ", clk.core);
    nav_node_params_default(&params);
    report("nav_node_init: ", (uint32_t)nav_node_init(&node, &params));
    can_status = can_init(clk.apb1);
    uart_puts("bxcan init: ");
    uart_puts(nav_status_name(can_status));
    uart_puts("\r\n");
#ifdef FW_QEMU
    report("systick ms: ", ms);
    board_exit(can_status == NAV_E_TIMEOUT ? 0 : 1); /* QEMU models no bxCAN: a bounded timeout */
#endif
    iwdg_init();
    for (;;) {
        while (nav_bxcan_receive(&can, &f) != 0u) {
            (void)nav_node_rx(&node, &f);
            if (f.id == 0x080u) {
                deadline = ms + FW_WINDOW_MS;
                armed = 1u;
            }
        }
        if (armed != 0u && (int32_t)(ms - deadline) >= 0) {
            uint32_t n = 0u, i;
            armed = 0u;
            (void)nav_node_tick(&node, out, &n);
            for (i = 0u; i < n; ++i) {
                uint32_t start = ms;
                while (nav_bxcan_send(&can, &out[i]) == NAV_E_BUSY && ms - start < 2u) {
                } /* a mailbox frees within a frame time (0.25 ms at 500 kbit/s) */
            }
        }
        (void)nav_bxcan_errors(&can);
        if ((int32_t)(ms - next_status) >= 0) {
            next_status += 1000u;
            report("rx ", can.rx_frames);
            report("bus-off ", can.bus_off);
        }
        IWDG_KR = 0xAAAAu; /* refresh */
    }
}
