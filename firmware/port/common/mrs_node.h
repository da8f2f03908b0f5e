/* The CAN side of every port (host, STM32, QEMU): frames in (SYNC, SENSORS, SENSORS_AUX, VEHICLE) are
 * checked (length, CRC, rolling counter), decoded with the generated codec into the core's inputs; each
 * step runs the core and writes STATUS when due, then COMMAND (the last frame of a step). Port-independent: no
 * I/O, no heap, no globals (the port owns one mrs_node_t). host/mrseat/control/node.py mirrors this file bit for
 * bit. */
#ifndef MRS_NODE_H
#define MRS_NODE_H

#include <stdint.h>

#include "mrs_core.h"

/* Message trackers of the rolling-counter check, one per received message. */
#define MRS_NODE_RX_SYNC 0u
#define MRS_NODE_RX_SENSORS 1u
#define MRS_NODE_RX_AUX 2u
#define MRS_NODE_RX_VEHICLE 3u
#define MRS_NODE_RX_COUNT 4u

/* Frames one step can write: COMMAND and STATUS. */
#define MRS_NODE_MAX_OUT 2u

/* A classic CAN frame with a standard id (flags such as EFF/RTR/ERR make id > 0x7FF: dropped). */
typedef struct {
    uint32_t id;
    uint8_t len;
    uint8_t data[8];
} mrs_frame_t;

typedef struct {
    uint32_t rx_frames;     /* every frame handed to mrs_node_receive */
    uint32_t rx_crc_errors; /* dropped: CRC mismatch */
    uint32_t rx_bad_length; /* dropped: len != 8 or id > 0x7FF */
    uint32_t rx_ignored;    /* not ours to read (other traffic, our own COMMAND/STATUS) */
    uint32_t rx_lost;       /* frames missing by the rolling counters (4 bits: a burst of 16 is not seen) */
    uint32_t steps;         /* mrs_node_step calls */
    uint32_t tx_command;
    uint32_t tx_status;
    /* Exact counts of what the core missed, which the 4-bit counters cannot give: steps that ran without a fresh
     * SENSORS (or SENSORS_AUX) since the first one came. A bench sends SENSORS every tick, so sensors_missed is
     * the SENSORS frames lost; SENSORS_AUX comes every 2nd tick (config/can/bus.toml), so a clean run also counts
     * the steps between. */
    uint32_t sensors_missed;
    uint32_t aux_missed;
} mrs_node_stats_t;

typedef struct {
    mrs_state_t core;
    mrs_inputs_t inputs; /* latest decoded values; fresh = messages since the last step */
    mrs_node_stats_t stats;
    float duty;                   /* the core's H-bridge duty of the last step (what a board's PWM applies) */
    uint32_t status_period_ticks; /* STATUS at least this often (100 Hz) */
    uint32_t status_step;         /* stats.steps when STATUS was last sent */
    uint16_t status_faults;       /* the six raw fields of the last STATUS sent */
    uint16_t status_v0_raw;
    uint16_t status_mass_raw;
    uint8_t status_mode;
    uint8_t status_scheme;
    uint8_t status_v0_source;
    uint8_t status_sent; /* 0 until the first STATUS */
    uint8_t tx_command_counter;
    uint8_t tx_status_counter;
    uint8_t rx_seen[MRS_NODE_RX_COUNT];
    uint8_t rx_last[MRS_NODE_RX_COUNT];
} mrs_node_t;

/* mrs_init of the core and a fresh node. Any NULL argument: nothing is done. */
void mrs_node_init(mrs_node_t *n, const mrs_params_t *params, uint32_t params_crc, const mrs_lut_t *lut);
/* Take one received frame: 1 when it is a valid SYNC (a lockstep step is due), else 0 (NULL: 0). */
int mrs_node_receive(mrs_node_t *n, const mrs_frame_t *f);
/* One control step: writes STATUS when due, then COMMAND, into out[0..max_out-1] and returns how many.
 * With max_out < 2 only COMMAND is written; a frame that is not written does not advance its counter and
 * a due STATUS stays due.
 * NULL n or out: nothing is done, 0. */
uint32_t mrs_node_step(mrs_node_t *n, mrs_frame_t *out, uint32_t max_out);
/* A copy of the counters (nothing when either pointer is NULL). */
void mrs_node_stats(const mrs_node_t *n, mrs_node_stats_t *stats);

/* The faults a port keeps across a re-init: a latched driver fault is a fault of the hardware, not of the
 * parameter set, so a PARAM_SET or a store reload (mrs_node_init again) must not clear it and let the bridge
 * drive a short again. A real H-bridge driver keeps its over-current latch until power-cycle; an open coil stays
 * open. */
#define MRS_NODE_DRIVER_LATCH ((uint16_t)(MRS_FAULT_COIL_OPEN | MRS_FAULT_OVERCURRENT))
/* mrs_node_init again, keeping the MRS_NODE_DRIVER_LATCH bits of the node's faults, then mrs_flag_faults of bits
 * (the port's STORE / RESET) on top. On a zeroed node (a static one before its first init) it is mrs_node_init
 * and the flags. Any NULL argument: nothing is done. */
void mrs_node_restart(mrs_node_t *n, const mrs_params_t *params, uint32_t params_crc, const mrs_lut_t *lut,
                      uint16_t bits);

#endif
