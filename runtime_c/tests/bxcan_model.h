/* A register-level model of the STM32F4 bxCAN peripheral for host tests of the driver
 * (runtime_c/board/stm32f405/nav_bxcan.c, compiled against it by bxcan_model.c). It reacts to
 * register reads and writes as RM0090 describes: the sleep/initialization handshake (MSR.INAK
 * and SLAK follow MCR after a number of MSR reads), BTR and the filter registers writable only
 * in their init modes, three transmit mailboxes (TME, RQCP, TXOK, TERR), receive FIFO 0 of three
 * messages with acceptance filtering (16- and 32-bit, list and mask) and overrun, and the error
 * counters with error passive and bus-off. Not modelled: FIFO 1, time-triggered mode, sleep
 * wake-up, interrupts, CAN2. */
#ifndef BXCAN_MODEL_H
#define BXCAN_MODEL_H

#include <stdint.h>

#include "nav_bxcan.h"

typedef struct bxcan_model_frame {
    uint32_t id;   /* 11- or 29-bit identifier */
    uint32_t ide;  /* 1: extended */
    uint32_t rtr;  /* 1: remote */
    uint32_t len;
    uint8_t data[8];
} bxcan_model_frame_t;

extern nav_bxcan_regs_t bxcan_model_regs; /* the registers the driver is given */

void bxcan_model_reset(void);              /* reset values (RM0090), empty FIFO, no pending TX */
void bxcan_model_set_handshake(uint32_t reads, uint32_t bus_idle);
/* MSR reads before INAK/SLAK follow a request; bus_idle 0: INAK never clears (bus dominant) */
void bxcan_model_set_hold_tx(uint32_t hold); /* 1: mailboxes stay pending until transmitted */
uint32_t bxcan_model_deliver(const bxcan_model_frame_t *f); /* 1 if a filter took it into FIFO 0 */
uint32_t bxcan_model_transmit(bxcan_model_frame_t *out, uint32_t ok);
/* complete the oldest pending mailbox (ok 0: with a transmit error); 1 if there was one */
uint32_t bxcan_model_fifo_level(void);
void bxcan_model_set_error_counters(uint32_t tec, uint32_t rec);
uint32_t bxcan_model_read(volatile uint32_t *reg);
void bxcan_model_write(volatile uint32_t *reg, uint32_t value);

#endif /* BXCAN_MODEL_H */
