/* The flash interface of the STM32F405 (RM0090 §3): erase the store sector (11) and program it, word by word
 * (x32 parallelism: VDD 2.7-3.6 V), with bounded waits and a read-back of everything it writes.
 *
 * While the flash is busy every fetch from it stalls the core (RM0090 3.5): code in flash simply waits, and the
 * main loop, the interrupts and the watchdog kicks with it. A sector erase takes about 1 s (2 s at most,
 * datasheet t_ERASE128KB at x32), longer than the independent watchdog's 250 ms, so the watchdog's period is
 * raised to its longest (about 32 s) for the write and put back to 250 ms after it. (Code run from RAM would
 * avoid the stall, but needs an executable RAM section, i.e. an RWX load segment.) The bounded waits on BSY
 * count milliseconds with SysTick's COUNTFLAG. The controller does not run meanwhile, so the port saves only
 * when the node is not STROKING; bytes arriving on the USARTs during the erase are lost (overrun).
 *
 * QEMU 7.2's netduinoplus2 has no model of the flash interface (its registers read 0 and ignore writes) and its
 * flash is ROM: the waits end at once, but the erase leaves the sector as it was, which the read-back finds
 * (MRS_FLASH_ERR_VERIFY). */
#ifndef MRS_FLASH_H
#define MRS_FLASH_H

#include <stdint.h>

#define MRS_FLASH_STORE_SECTOR 11u
#define MRS_FLASH_STORE_ADDR 0x080E0000u
#define MRS_FLASH_STORE_SIZE 0x00020000u
#define MRS_FLASH_ERASE_TIMEOUT_MS 4000u /* twice the datasheet's maximum */
#define MRS_FLASH_WORD_TIMEOUT_MS 2u     /* 100 us at most per word */

typedef enum {
    MRS_FLASH_OK = 0,
    MRS_FLASH_ERR_ARG = 1,     /* NULL data, or more words than the sector holds */
    MRS_FLASH_ERR_LOCKED = 2,  /* the unlock sequence did not clear LOCK */
    MRS_FLASH_ERR_TIMEOUT = 3, /* BSY did not clear within the bound */
    MRS_FLASH_ERR_HW = 4,      /* the flash reported an error (WRPERR, PGAERR, PGPERR, PGSERR, OPERR) */
    MRS_FLASH_ERR_VERIFY = 5   /* the sector does not read back as erased, or as written */
} mrs_flash_status_t;

/* Erase sector 11 and program words[0..count-1] at its start, then read it back; the flash is locked again
 * and the watchdog's period restored whatever happens. */
mrs_flash_status_t mrs_flash_write_store(const uint32_t *words, uint32_t count);

#endif
