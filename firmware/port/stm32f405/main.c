/* The board's main loop: CAN as SLCAN on USART1 and on bxCAN1 (when a controller answers; not under QEMU), the
 * node (port/common/mrs_node.c), the parameter set and lookup table from the store sector
 * (port/common/mrs_store.c), the H-bridge PWM, a watchdog and a fault LED. MAVLink on USART2
 * (port/common/mrs_mavlink.c): parameters, telemetry, and saving the store sector (mrs_flash.c; where the flash
 * cannot be programmed, as under QEMU, the saved image is kept in RAM and stands in for the sector until reset).
 *
 * What steps the node. On a bench the plant sends SYNC every tick and the node steps on each (lockstep: the
 * first SYNC latches this, and stops TIM2). A seat has no SYNC: after MRS_FREE_RUN_AFTER_FRAMES SENSORS frames
 * without one, TIM2's tick at the control rate steps the node (free-running, latched), with the coil current
 * from the board's own ADC. Before either, nothing steps: no sensors, nothing to control.
 * After every step the PWM takes the step's duty. Nothing allocates; everything is static.
 *
 * How it came up is part of its state. A store sector mrs_store_load_why refuses (any status but OK and EMPTY)
 * is refused whole: the node runs on the compiled-in defaults and MRS_LUT with MRS_FAULT_STORE; a watchdog or
 * brown-out reset (RCC_CSR) sets MRS_FAULT_RESET. Both are flagged after every mrs_node_init (mrs_flag_faults,
 * so they are in STATUS on CAN and MRSEAT_STATUS on MAVLink) and told, one STATUSTEXT each, to the first ground
 * station that talks (mrs_mav_boot_notice); STORE is dropped once the flash sector holds a valid image: a save
 * programmed it, or a reload accepted the sector's image (not a RAM copy of a save that did not reach the flash:
 * the next boot still finds the refused sector). A latched driver fault (COIL_OPEN, OVERCURRENT) survives every
 * re-init (mrs_node_restart): a PARAM_SET in FAULT must not let the bridge drive a short again.
 * The boot is timed with SysTick from the reset vector (mrs_boot_counts, for a debugger or QEMU's monitor). */
#include <stddef.h>
#include <stdint.h>

#include "mrs_adc.h"
#include "mrs_board.h"
#include "mrs_can_gen.h"
#include "mrs_bxcan.h"
#include "mrs_flash.h"
#include "mrs_mavlink.h"
#include "mrs_node.h"
#include "mrs_profile.h"
#include "mrs_slcan.h"
#include "mrs_store.h"
#include "mrs_timers.h"
#include "mrs_usart.h"
#include "stm32f405.h"

#define MRS_BAUD 115200u               /* the SLCAN and MAVLink links (QEMU ignores it) */
#define MRS_CAN_BITRATE 1000000u       /* config/can/bus.toml */
#define MRS_FREE_RUN_AFTER_FRAMES 200u /* SENSORS frames without a SYNC (100 ms at 2 kHz): a seat, not a bench */
#define MRS_SLCAN_OUT 32u
#define MRS_MAV_OUT 256u /* MAVLink bytes per poll at most (>= MRS_MAV_FRAME_MAX) */
/* The RAM copy of a saved store image: room for 64 parameters and the largest lookup table. */
#define MRS_STORE_RAM_BYTES (44u + 4u * 64u + 4u * (uint32_t)MRS_LUT_MAX_V * (uint32_t)MRS_LUT_MAX_M)

/* The store sector (flash sector 11, stm32f405.ld): written by `mrseat` (QEMU: -device loader). */
extern const uint8_t _mrs_store_start[];
extern const uint8_t _mrs_store_end[];
/* The GNU build-id note (stm32f405.ld): 16-byte header, then the 20-byte SHA-1. */
extern const uint8_t _mrs_build_id[];
#define MRS_BUILD_ID_NOTE_SIZE 36u

typedef enum { STEP_UNDECIDED = 0, STEP_ON_SYNC = 1, STEP_ON_TICK = 2 } step_source_t;

static mrs_usart_t can_link;
static mrs_bxcan_t can_bus;
static mrs_usart_t mav_link;
static mrs_slcan_t slcan;
static mrs_node_t node;
static mrs_params_t params;
static mrs_lut_t lut;
static mrs_clocks_t clocks;
static mrs_mav_t mav;
static uint8_t mav_out[MRS_MAV_OUT];
static uint32_t store_ram[(MRS_STORE_RAM_BYTES + 3u) / 4u]; /* words: the flash is programmed by words */
static uint32_t store_ram_length;                           /* 0: no RAM copy, the sector is the store */
static mrs_lut_t lut_loaded;                                /* scratch of a reload (too big for the stack) */
/* What a debugger (or QEMU's gdb stub) can read: how the board came up. */
volatile uint32_t mrs_store_status;
volatile uint32_t mrs_loop_count;
volatile uint32_t mrs_store_saved;   /* last save: 0 none, 1 to flash, 2 kept in RAM, 3 failed */
volatile uint32_t mrs_flash_status;  /* mrs_flash_status_t of the last save */
volatile uint32_t mrs_bxcan_status;  /* mrs_bxcan_status_t of the start-up (QEMU: MRS_BXCAN_NO_INIT_ACK) */
volatile uint32_t mrs_step_source;   /* step_source_t */
volatile uint32_t mrs_tick_count;    /* TIM2 control ticks (written by its interrupt only) */
volatile uint32_t mrs_tick_overruns; /* ticks not served: another came first (written by the main loop only) */
volatile uint32_t mrs_reset_csr;     /* RCC_CSR at boot (QEMU: 0, it has no RCC model) */
volatile uint32_t mrs_boot_faults;   /* MRS_FAULT_STORE / MRS_FAULT_RESET flagged after each mrs_node_init */
/* SysTick counts (core clock) from the reset vector to: the clocks set, the store loaded (its CRC and checks),
 * bxCAN started (QEMU: its full INAK timeout), the main loop entered; then of the first step (to its COMMAND
 * sent) since the main loop was entered, which includes waiting for the first SYNC. 0 until reached. */
volatile uint32_t mrs_boot_counts[5];
static uint32_t ticks_served;         /* mrs_tick_count when the main loop last looked */
static uint32_t sensors_without_sync; /* SENSORS frames while undecided (no SYNC yet) */

void USART1_IRQHandler(void);
void USART2_IRQHandler(void);
void TIM2_IRQHandler(void);
void CAN1_RX0_IRQHandler(void);

void USART1_IRQHandler(void)
{
    mrs_usart_isr(&can_link);
}

void USART2_IRQHandler(void)
{
    mrs_usart_isr(&mav_link);
}

void TIM2_IRQHandler(void)
{
    if (mrs_tick_isr(MRS_TIM2)) {
        mrs_tick_count = mrs_tick_count + 1u;
    }
}

void CAN1_RX0_IRQHandler(void)
{
    mrs_bxcan_isr_rx0(&can_bus);
}

static void send_frames(const mrs_frame_t *frames, uint32_t count)
{
    char line[MRS_SLCAN_OUT];
    uint32_t i;
    for (i = 0u; i < count; i++) {
        const uint32_t length = mrs_slcan_encode(&frames[i], line, (uint32_t)sizeof line);
        (void)mrs_usart_write(&can_link, (const uint8_t *)line, length);
    }
}

/* One control step: the node's STATUS and COMMAND out on both links, the duty to the H-bridge. */
static void step_node(void)
{
    mrs_frame_t out[MRS_NODE_MAX_OUT];
    uint32_t i;
    const uint32_t before = MRS_SYST_CVR;
    const uint32_t count = mrs_node_step(&node, out, MRS_NODE_MAX_OUT);
    mrs_profile_record(before, MRS_SYST_CVR, MRS_SYST_RVR + 1u);
    mrs_pwm_set(MRS_TIM3, node.duty);
    send_frames(out, count);
    if (mrs_boot_counts[4] == 0u) {
        /* the first COMMAND of this boot is on the wire: ms since the loop began (SysTick), in counts */
        mrs_boot_counts[4] = mrs_board_ms() * (MRS_SYST_RVR + 1u) + (MRS_SYST_RVR - MRS_SYST_CVR) + 1u;
    }
    for (i = 0u; i < count; i++) {
        (void)mrs_bxcan_send(&can_bus, &out[i]); /* nothing when bxCAN is not up */
    }
    mrs_mav_note_frames(&mav, out, count);
}

/* A frame from either link: a SYNC steps the node (and latches lockstep) unless the tick already drives it;
 * SENSORS frames without any SYNC latch free-running. Counting frames, not time, keeps the choice independent
 * of how fast a link or an emulator delivers them. */
static void take_frame(const mrs_frame_t *frame)
{
    const int sync = mrs_node_receive(&node, frame);
    if (mrs_step_source == (uint32_t)STEP_UNDECIDED && frame->id == MRS_CAN_SENSORS_FRAME_ID) {
        sensors_without_sync++;
        if (sensors_without_sync >= MRS_FREE_RUN_AFTER_FRAMES) {
            mrs_step_source = (uint32_t)STEP_ON_TICK;
        }
    }
    if (sync && mrs_step_source != (uint32_t)STEP_ON_TICK) {
        if (mrs_step_source != (uint32_t)STEP_ON_SYNC) {
            mrs_step_source = (uint32_t)STEP_ON_SYNC;
            mrs_tick_stop(MRS_TIM2); /* the bench's SYNC is the clock now: no tick interrupt inside a step */
        }
        step_node();
    }
}

/* A TIM2 tick, once free-running: a step with the coil current the board measures itself. */
static void serve_tick(void)
{
    const uint32_t count = mrs_tick_count; /* one read: the interrupt may add more meanwhile, served next loop */
    if (count == ticks_served) {
        return;
    }
    mrs_tick_overruns = mrs_tick_overruns + (count - ticks_served - 1u); /* one step however many came */
    ticks_served = count;
    if (mrs_step_source == (uint32_t)STEP_ON_TICK) {
        node.inputs.coil_current_A = mrs_adc_read_coil_current_A(MRS_ADC1, MRS_ADC_WAIT_SPINS);
        node.inputs.bus_voltage_V = mrs_adc_read_bus_voltage_V(MRS_ADC1, MRS_ADC_WAIT_SPINS);
        node.inputs.fresh |= MRS_FRESH_AUX; /* a failed conversion is NaN: MRS_FAULT_CURRENT, MRS_FAULT_SUPPLY */
        step_node();
    }
}

static void service_bus(void)
{
    mrs_frame_t frame;
    while (mrs_bxcan_read(&can_bus, &frame)) {
        take_frame(&frame);
    }
}

/* The node with the live set and table, and the tick at its control rate. A re-init (PARAM_SET, reload) keeps
 * the driver's latch: COIL_OPEN and OVERCURRENT are flagged again with STORE / RESET, as a real H-bridge driver
 * keeps its over-current latch until power-cycle; a new parameter set does not mend a shorted coil. */
static void start_control(uint32_t crc)
{
    mrs_node_restart(&node, &params, crc, &lut, (uint16_t)mrs_boot_faults);
    if (mrs_step_source != (uint32_t)STEP_ON_SYNC) {
        (void)mrs_tick_start(MRS_TIM2, clocks.apb1_timer_hz, (uint32_t)(params.ctl_rate_hz + 0.5f));
    }
}

static void service_can(void)
{
    uint8_t byte;
    while (mrs_usart_read(&can_link, &byte)) {
        mrs_frame_t frame;
        char reply[MRS_SLCAN_OUT];
        uint32_t reply_length = 0u;
        const int what = mrs_slcan_feed(&slcan, byte, &frame, reply, (uint32_t)sizeof reply, &reply_length);
        if (what == MRS_SLCAN_REPLY) {
            (void)mrs_usart_write(&can_link, (const uint8_t *)reply, reply_length);
        } else if (what == MRS_SLCAN_FRAME) {
            take_frame(&frame);
        }
    }
}

/* MAV_CMD_PREFLIGHT_STORAGE write: the live set and the table as a store image, programmed into the sector;
 * kept in RAM when that fails. */
static void save_store(void)
{
    uint8_t *bytes = (uint8_t *)store_ram;
    const uint32_t length = mrs_store_write(&params, &lut, bytes, (uint32_t)sizeof store_ram);
    mrs_mav_stored_t how = MRS_MAV_STORE_FAILED;
    if (length != 0u) {
        const uint32_t words = (length + 3u) / 4u;
        uint32_t i;
        for (i = length; i < 4u * words; i++) {
            bytes[i] = 0xFFu; /* as erased flash */
        }
        mrs_flash_status = (uint32_t)mrs_flash_write_store(store_ram, words);
        if (mrs_flash_status == (uint32_t)MRS_FLASH_OK) {
            how = MRS_MAV_STORED_FLASH;
            store_ram_length = 0u;
            /* the sector holds a valid image again (from the next init); one kept in RAM does not count: the
             * next boot still finds the refused sector */
            mrs_boot_faults &= ~(uint32_t)MRS_FAULT_STORE;
        } else {
            how = MRS_MAV_STORED_RAM;
            store_ram_length = length;
        }
    }
    mrs_store_saved = (uint32_t)how + 1u;
    mrs_mav_store_done(&mav, how);
}

/* MAV_CMD_PREFLIGHT_STORAGE read: the store (its RAM copy when there is one) back into the live set and table.
 * STORE is dropped only when the image read is the sector's: a RAM copy is what a failed save kept, the set in
 * force then is the one saved, as after the save itself, which keeps STORE (save_store). */
static void load_store(void)
{
    const int from_ram = store_ram_length != 0u;
    const uint8_t *image = from_ram ? (const uint8_t *)store_ram : _mrs_store_start;
    const uint32_t size =
        from_ram ? store_ram_length : (uint32_t)((uintptr_t)_mrs_store_end - (uintptr_t)_mrs_store_start);
    mrs_params_t loaded;
    uint32_t crc = 0u;
    const mrs_store_status_t status = mrs_store_load(image, size, &loaded, &crc, &lut_loaded);
    if (status != MRS_STORE_OK) {
        mrs_mav_load_done(&mav, 0, mrs_store_status_name(status));
        return;
    }
    params = loaded;
    lut = lut_loaded;
    if (!from_ram) {
        mrs_boot_faults &= ~(uint32_t)MRS_FAULT_STORE; /* the sector holds a valid image */
    }
    start_control(crc);
    mav.params_changed = 0u;
    mrs_mav_load_done(&mav, 1, NULL);
}

/* Poll, then feed: the endpoint judges what it receives by the mode of its last poll, which is then the node's
 * mode after this loop's steps; the replies go out at the next poll (the next loop, at most 1 ms later). */
static void service_mav(void)
{
    uint8_t byte;
    uint32_t room = mrs_usart_tx_free(&mav_link);
    uint32_t length;
    if (room > (uint32_t)sizeof mav_out) {
        room = (uint32_t)sizeof mav_out;
    }
    length = mrs_mav_poll(&mav, mrs_board_ms(), &node, mav_out, room);
    if (length > 0u) {
        (void)mrs_usart_write(&mav_link, mav_out, length);
    }
    /* a storage request is served before anything after it is read: a PARAM_SET behind a reload applies to the
     * reloaded set, one before a save is saved */
    while (mav.save_requested == 0u && mav.load_requested == 0u && mrs_usart_read(&mav_link, &byte)) {
        mrs_mav_feed(&mav, byte);
    }
    /* what changes the controller waits for the end of a stroke */
    if (node.core.mode != (uint8_t)MRS_MODE_STROKING) {
        if (mav.save_requested != 0u) {
            save_store();
        }
        if (mav.load_requested != 0u) {
            load_store();
        }
        if (mav.params_changed != 0u) {
            mav.params_changed = 0u;
            start_control(mrs_params_crc(&params));
        }
    }
}

/* The STATUSTEXTs of how the board came up, one each so neither is cut: the reset cause, the store's refusal
 * ("store refused: BAD_RANGE TTC_MIN_LEFT_M"). Nothing when there is nothing to tell. */
static void boot_notice(mrs_mav_t *m, uint32_t cause, mrs_store_status_t status, uint16_t bad)
{
    static const char *const causes[3] = {"", "watchdog reset", "brown-out reset"};
    char reason[MRS_MAV_TEXT_MAX + 1u];
    const int refused = status != MRS_STORE_OK && status != MRS_STORE_EMPTY;
    if (refused) {
        (void)mrs_store_reason(reason, (uint32_t)sizeof reason, status, bad);
    }
    mrs_mav_boot_notice(m, causes[cause < 3u ? cause : 0u], refused ? reason : NULL);
}

int main(void)
{
    const uint8_t *build_id = NULL;
    uint32_t build_id_length;
    uint32_t crc = 0u;
    uint32_t cause;
    uint16_t bad_param = 0u;
    const uint32_t store_size = (uint32_t)((uintptr_t)_mrs_store_end - (uintptr_t)_mrs_store_start);
    mrs_reset_csr = mrs_board_reset_flags();
    cause = mrs_board_reset_cause(mrs_reset_csr);
    mrs_board_clocks(&clocks);
    mrs_profile_init();
    mrs_board_pins();
    mrs_boot_counts[0] = mrs_board_boot_counts();
    mrs_store_status = (uint32_t)mrs_store_load_why(_mrs_store_start, store_size, &params, &crc, &lut, &bad_param);
    mrs_boot_counts[1] = mrs_board_boot_counts();
    if (mrs_store_status != (uint32_t)MRS_STORE_OK && mrs_store_status != (uint32_t)MRS_STORE_EMPTY) {
        mrs_boot_faults |= MRS_FAULT_STORE; /* refused whole: params and lut are the defaults and MRS_LUT */
    }
    if (cause != 0u) {
        mrs_boot_faults |= MRS_FAULT_RESET;
    }
    (void)mrs_pwm_start(MRS_TIM3, clocks.apb1_timer_hz); /* both bridge inputs low until the first step */
    mrs_adc_start(MRS_ADC1);
    mrs_bxcan_status =
        (uint32_t)mrs_bxcan_init(&can_bus, MRS_CAN1, clocks.apb1_hz, MRS_CAN_BITRATE, MRS_BXCAN_WAIT_SPINS);
    mrs_boot_counts[2] = mrs_board_boot_counts();
    start_control(crc);
    mrs_slcan_init(&slcan);
    build_id_length = mrs_mav_build_id_note(_mrs_build_id, MRS_BUILD_ID_NOTE_SIZE, &build_id);
    mrs_mav_init(&mav, &params, build_id, build_id_length);
    boot_notice(&mav, cause, (mrs_store_status_t)mrs_store_status, bad_param);
    mrs_usart_init(&can_link, MRS_USART1_BASE, MRS_USART1_IRQN, clocks.apb2_hz, MRS_BAUD);
    mrs_usart_init(&mav_link, MRS_USART2_BASE, MRS_USART2_IRQN, clocks.apb1_hz, MRS_BAUD);
    mrs_boot_counts[3] = mrs_board_boot_counts(); /* the loop is next: from here SysTick counts milliseconds */
    mrs_board_systick(clocks.sysclk_hz);
    mrs_board_irq(MRS_TIM2_IRQN, 2u);
    if (can_bus.up != 0u) {
        mrs_board_irq(MRS_CAN1_RX0_IRQN, 3u);
    }
    mrs_board_watchdog_start();
    mrs_irq_enable();
    for (;;) {
        mrs_board_watchdog_kick();
        service_can();
        service_bus();
        serve_tick();
        /* counted before USART1 is drained: a debugger stopped at this store finds the round's SLCAN output
         * still in can_link.tx and may take it from there (qemu_gdb.py, as RTT's host reads its up-buffer);
         * under QEMU each status read of the drain wakes the emulator's main loop (docs/QEMU_LINK.md) */
        mrs_loop_count = mrs_loop_count + 1u;
        mrs_usart_poll_tx(&can_link);
        service_mav();
        mrs_usart_poll_tx(&mav_link);
        mrs_board_fault_led(node.core.faults != 0u);
        /* sleep only with nothing queued: an emulator without a TXE interrupt drains tx from this loop */
        mrs_irq_disable();
        if (can_link.rx_head == can_link.rx_tail && can_link.tx_head == can_link.tx_tail &&
            mav_link.rx_head == mav_link.rx_tail && mav_link.tx_head == mav_link.tx_tail &&
            can_bus.rx_head == can_bus.rx_tail && mrs_tick_count == ticks_served) {
            mrs_wait_for_interrupt();
        }
        mrs_irq_enable();
    }
}
