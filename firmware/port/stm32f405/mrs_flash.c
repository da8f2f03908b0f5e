#include "mrs_flash.h"

#include <stddef.h>

#include "stm32f405.h"

/* Flash interface registers (RM0090 3.9) */
#define FLASH_BASE 0x40023C00u
#define FLASH_ACR MRS_REG(FLASH_BASE + 0x00u)
#define FLASH_KEYR MRS_REG(FLASH_BASE + 0x04u)
#define FLASH_SR MRS_REG(FLASH_BASE + 0x0Cu)
#define FLASH_CR MRS_REG(FLASH_BASE + 0x10u)
#define FLASH_KEY1 0x45670123u
#define FLASH_KEY2 0xCDEF89ABu
#define SR_EOP (1u << 0)
#define SR_OPERR (1u << 1)
#define SR_WRPERR (1u << 4)
#define SR_PGAERR (1u << 5)
#define SR_PGPERR (1u << 6)
#define SR_PGSERR (1u << 7)
#define SR_BSY (1u << 16)
#define SR_ERRORS (SR_OPERR | SR_WRPERR | SR_PGAERR | SR_PGPERR | SR_PGSERR)
#define CR_PG (1u << 0)
#define CR_SER (1u << 1)
#define CR_SNB_SHIFT 3u
#define CR_PSIZE_X32 (2u << 8)
#define CR_STRT (1u << 16)
#define CR_LOCK (1u << 31)
#define ACR_DCEN (1u << 10)
#define ACR_DCRST (1u << 12)

/* Independent watchdog: status register (PR/RLR updates in progress) */
#define IWDG_SR MRS_REG(0x4000300Cu)
#define IWDG_SR_BUSY 0x3u
#define IWDG_PR_LONGEST 6u     /* LSI / 256 */
#define IWDG_RLR_LONGEST 4095u /* about 32 s */
#define IWDG_PR_NORMAL 1u      /* as mrs_board_watchdog_start: LSI / 8, 1000: 250 ms */
#define IWDG_RLR_NORMAL 1000u
#define IWDG_SPINS 100000u

#define SYST_COUNTFLAG (1u << 16)

static void watchdog_period(uint32_t pr, uint32_t rlr)
{
    uint32_t spins;
    MRS_IWDG_KR = MRS_IWDG_KEY_RELOAD;
    for (spins = 0u; spins < IWDG_SPINS && (IWDG_SR & IWDG_SR_BUSY) != 0u; spins++) {
    }
    MRS_IWDG_KR = MRS_IWDG_KEY_ACCESS;
    MRS_IWDG_PR = pr;
    MRS_IWDG_RLR = rlr;
    for (spins = 0u; spins < IWDG_SPINS && (IWDG_SR & IWDG_SR_BUSY) != 0u; spins++) {
    }
    MRS_IWDG_KR = MRS_IWDG_KEY_RELOAD;
}

/* BSY clear within timeout_ms (SysTick wraps, seen by COUNTFLAG, which reading clears); then the errors. */
static mrs_flash_status_t wait_ready(uint32_t timeout_ms)
{
    uint32_t ms = 0u;
    (void)MRS_SYST_CSR; /* start counting from a clear COUNTFLAG */
    while ((FLASH_SR & SR_BSY) != 0u) {
        MRS_IWDG_KR = MRS_IWDG_KEY_RELOAD;
        if ((MRS_SYST_CSR & SYST_COUNTFLAG) != 0u) {
            ms++;
            if (ms > timeout_ms) {
                return MRS_FLASH_ERR_TIMEOUT;
            }
        }
    }
    if ((FLASH_SR & SR_ERRORS) != 0u) {
        return MRS_FLASH_ERR_HW;
    }
    return MRS_FLASH_OK;
}

/* The data cache may hold the sector as it was before: reset it (it must be off for that). */
static void data_cache_reset(void)
{
    const uint32_t acr = FLASH_ACR;
    FLASH_ACR = acr & ~ACR_DCEN;
    FLASH_ACR = (acr & ~ACR_DCEN) | ACR_DCRST;
    FLASH_ACR = acr & ~(ACR_DCEN | ACR_DCRST);
    FLASH_ACR = acr & ~ACR_DCRST;
}

static mrs_flash_status_t erase_and_program(const uint32_t *words, uint32_t count)
{
    const volatile uint32_t *sector = (const volatile uint32_t *)(uintptr_t)MRS_FLASH_STORE_ADDR;
    volatile uint32_t *target = (volatile uint32_t *)(uintptr_t)MRS_FLASH_STORE_ADDR;
    mrs_flash_status_t status;
    uint32_t i;

    status = wait_ready(MRS_FLASH_WORD_TIMEOUT_MS); /* an operation still running: wait for it, bounded */
    if (status == MRS_FLASH_ERR_TIMEOUT) {
        return status;
    }
    if ((FLASH_CR & CR_LOCK) != 0u) {
        FLASH_KEYR = FLASH_KEY1;
        FLASH_KEYR = FLASH_KEY2;
    }
    if ((FLASH_CR & CR_LOCK) != 0u) {
        return MRS_FLASH_ERR_LOCKED;
    }
    FLASH_SR = SR_EOP | SR_ERRORS; /* clear what an earlier operation left (write 1 to clear) */

    /* erase: the fetch of the next instruction stalls until the erase ends */
    FLASH_CR = CR_SER | (MRS_FLASH_STORE_SECTOR << CR_SNB_SHIFT) | CR_PSIZE_X32;
    FLASH_CR = CR_SER | (MRS_FLASH_STORE_SECTOR << CR_SNB_SHIFT) | CR_PSIZE_X32 | CR_STRT;
    status = wait_ready(MRS_FLASH_ERASE_TIMEOUT_MS);
    FLASH_CR = CR_PSIZE_X32;
    data_cache_reset();
    if (status != MRS_FLASH_OK) {
        return status;
    }
    for (i = 0u; i < count; i++) {
        if (sector[i] != 0xFFFFFFFFu) {
            return MRS_FLASH_ERR_VERIFY;
        }
    }

    FLASH_CR = CR_PG | CR_PSIZE_X32;
    for (i = 0u; i < count; i++) {
        target[i] = words[i];
        status = wait_ready(MRS_FLASH_WORD_TIMEOUT_MS);
        if (status != MRS_FLASH_OK) {
            break;
        }
    }
    FLASH_CR = CR_PSIZE_X32;
    data_cache_reset();
    if (status != MRS_FLASH_OK) {
        return status;
    }
    for (i = 0u; i < count; i++) {
        if (sector[i] != words[i]) {
            return MRS_FLASH_ERR_VERIFY;
        }
    }
    return MRS_FLASH_OK;
}

mrs_flash_status_t mrs_flash_write_store(const uint32_t *words, uint32_t count)
{
    mrs_flash_status_t status;
    if (words == NULL || count > MRS_FLASH_STORE_SIZE / 4u) {
        return MRS_FLASH_ERR_ARG;
    }
    watchdog_period(IWDG_PR_LONGEST, IWDG_RLR_LONGEST);
    status = erase_and_program(words, count);
    FLASH_CR = CR_LOCK;
    watchdog_period(IWDG_PR_NORMAL, IWDG_RLR_NORMAL);
    return status;
}
