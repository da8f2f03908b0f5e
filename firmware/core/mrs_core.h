/* mrseat controller core: one state struct, init from a parameter set, one step per control tick.
 * No I/O, no heap, no recursion, float32 only. The Python mirror (host/mrseat/control/core.py) follows
 * this file and mrs_core.c statement for statement. */
#ifndef MRS_CORE_H
#define MRS_CORE_H

#include <stdint.h>

#include "mrs_lut.h"
#include "mrs_params.h"

#define MRS_G_MS2 9.81f

typedef enum {
    MRS_MODE_BOOT = 0,
    MRS_MODE_ARMED = 1,
    MRS_MODE_STROKING = 2,
    MRS_MODE_SETTLED = 3,
    MRS_MODE_FAULT = 4
} mrs_mode_t;

typedef enum {
    MRS_SCHEME_PASSIVE = 0,
    MRS_SCHEME_FIXED = 1,
    MRS_SCHEME_CSLC = 2,
    MRS_SCHEME_OC = 3,
    MRS_SCHEME_TTC = 4,
    MRS_SCHEME_TTC_CLOSED = 5
} mrs_scheme_t;

typedef enum {
    MRS_V0_NONE = 0,
    MRS_V0_VEHICLE = 1,   /* external sink-rate message */
    MRS_V0_FREE_FALL = 2, /* free-fall time of the seat accelerometer */
    MRS_V0_ONSET = 3      /* stroke rate at impact onset */
} mrs_v0_source_t;

/* Fault bits (latched until init). */
#define MRS_FAULT_PARAM 0x0001u       /* parameter set out of range or CRC mismatch */
#define MRS_FAULT_LUT 0x0002u         /* lookup table invalid (CRC, size, or a non-finite entry) */
#define MRS_FAULT_LOAD 0x0004u        /* load cell NaN or out of range */
#define MRS_FAULT_STROKE 0x0008u      /* stroke sensor NaN or out of range */
#define MRS_FAULT_ACCEL 0x0010u       /* accelerometer NaN or out of range */
#define MRS_FAULT_CURRENT 0x0020u     /* coil current sensor NaN or out of range */
#define MRS_FAULT_STALE 0x0040u       /* SENSORS not refreshed: the sensor link is lost */
#define MRS_FAULT_STALE_AUX 0x0080u   /* SENSORS_AUX (coil current) not refreshed */
#define MRS_FAULT_FROZEN 0x0100u      /* load, or stroke under load, frozen while stroking */
#define MRS_FAULT_VEHICLE 0x0200u     /* VEHICLE message out of range (its data is then ignored) */
#define MRS_FAULT_COIL_OPEN 0x0400u   /* coil current does not follow the drive (open coil or lead) */
#define MRS_FAULT_OVERCURRENT 0x0800u /* coil current sense above FS_OC_A (coil/lead short, H-bridge fault) */
/* bus voltage below FS_VBUS_LOW x CUR_VBUS_V, or not available / outside [SNS_VBUS_MIN_V, SNS_VBUS_MAX_V] (then the
 * last valid reading is used, CUR_VBUS_V before any): not critical, the command is capped at the current the supply
 * can still reach, and open-loop TTC hands over to the closed-loop law once the table's current is out of reach */
#define MRS_FAULT_SUPPLY 0x1000u
/* the parameter store was refused at boot: running on the compiled-in defaults and table (set by the port
 * after mrs_init, mrs_flag_faults) */
#define MRS_FAULT_STORE 0x2000u
#define MRS_FAULT_RESET 0x4000u /* started after a watchdog or brown-out reset (set by the port) */
/* 0x8000 unused. Faults that put the device in FAULT; the others are reported and the seat keeps control: a bad
 * VEHICLE message only means its data is not used, a low supply a re-plan, STORE and RESET are boot history. */
#define MRS_FAULTS_CRITICAL \
    ((uint16_t)(0xFFFFu & ~(MRS_FAULT_VEHICLE | MRS_FAULT_SUPPLY | MRS_FAULT_STORE | MRS_FAULT_RESET)))

/* Input freshness bits: which messages arrived since the last tick. */
#define MRS_FRESH_SENSORS 0x01u
#define MRS_FRESH_AUX 0x02u
#define MRS_FRESH_VEHICLE 0x04u

/* VEHICLE flags */
#define MRS_VEH_SINK_VALID 0x01u
#define MRS_VEH_MASS_VALID 0x02u

typedef struct {
    float load_N;          /* stroking load, compression positive */
    float stroke_m;        /* absorber stroke, compression positive */
    float seat_accel_ms2;  /* seat accelerometer along the spine: specific force, +g at rest, 0 in free fall */
    float coil_current_A;  /* measured coil current */
    float bus_voltage_V;   /* measured H-bridge supply (SENSORS_AUX; NaN = not available) */
    float sink_rate_m_s;   /* VEHICLE: sink rate, downward positive */
    float vehicle_mass_kg; /* VEHICLE: mass carried by the seat */
    uint8_t fresh;         /* MRS_FRESH_* */
    uint8_t vehicle_flags; /* MRS_VEH_* */
} mrs_inputs_t;

typedef struct {
    float duty;           /* H-bridge duty, -1..1 */
    float current_cmd_A;  /* commanded coil current after clamp and slew limit */
    float yield_cmd_N;    /* yield force the scheme asks for */
    float force_target_N; /* stroking-load target (CSLC, OC), else 0 */
    float v0_est_m_s;     /* drop velocity estimate */
    float mass_est_kg;    /* total mass used (carried mass + CTL_SEAT_MASS_KG) */
    uint16_t faults;      /* latched MRS_FAULT_* */
    uint8_t mode;         /* mrs_mode_t */
    uint8_t v0_source;    /* mrs_v0_source_t */
    uint8_t scheme;       /* mrs_scheme_t */
} mrs_outputs_t;

typedef struct {
    mrs_params_t p;
    const mrs_lut_t *lut;
    float dt_s;
    uint8_t mode;
    uint8_t scheme;
    uint16_t faults;
    /* estimation */
    float prev_stroke_m;
    float rate_m_s;         /* low-passed stroke rate */
    float free_fall_s;      /* length of the current (or last) free-fall interval */
    float free_fall_run_s;  /* running free-fall time */
    uint8_t above_count;    /* consecutive ticks above the free-fall level */
    float vehicle_sink_m_s; /* last valid VEHICLE sink rate */
    float vehicle_mass_kg;  /* last valid VEHICLE mass */
    uint16_t vehicle_age;   /* ticks since the last valid VEHICLE sink rate */
    uint16_t free_fall_age; /* ticks since the last free-fall interval ended */
    uint8_t have_vehicle_sink;
    uint8_t have_vehicle_mass;
    uint8_t trigger_count;
    uint8_t v0_source;
    float v0_m_s;
    float mass_kg;
    /* force feedback */
    float integral_kN_s;
    float ttc_yield_N; /* closed-loop TTC yield force (rate limited) */
    /* current loop */
    float current_cmd_A;
    float current_integral;
    float prev_duty;     /* the duty of the last tick: what drove the coil since the last reading */
    float vbus_use_V;    /* the last valid measured bus voltage, else CUR_VBUS_V */
    float i_reach_A;     /* the current the supply can still reach: min(CUR_MAX_A, vbus_use_V / CUR_R_OHM) */
    uint16_t open_count; /* consecutive fresh readings below FS_OPEN_A under a drive of >= 4 FS_OPEN_A */
    uint8_t vbus_ok;     /* the last SENSORS_AUX carried a valid bus voltage: the drive estimate can be trusted */
    uint8_t ttc_closed;  /* open-loop TTC handed over to the closed-loop law (supply out of reach, or a late latch) */
    /* supervision */
    uint16_t sensors_age;
    uint16_t aux_age;
    uint16_t load_frozen_count;
    uint16_t stroke_frozen_count;
    float last_load_N;
    float last_stroke_m;
    /* the latest values that passed the checks: the schemes never read a stale or invalid input */
    float load_ok_N;
    float stroke_ok_m;
    float current_ok_A;
    float accel_ok_ms2;
    float mass_meas_kg; /* closed-loop TTC: load / specific force, low-passed */
    uint16_t settle_count;
    float settle_ref_m; /* stroke when the settle count began */
    uint8_t have_prev;
} mrs_state_t;

/* Start from a parameter set, the CRC it was stored with (mrs_params_crc at save time) and a lookup
 * table. Checks all three: an out-of-range set, a CRC mismatch or a bad table starts in FAULT. */
void mrs_init(mrs_state_t *s, const mrs_params_t *params, uint32_t params_crc, const mrs_lut_t *lut);
/* One control tick. */
void mrs_step(mrs_state_t *s, const mrs_inputs_t *in, mrs_outputs_t *out);
/* Latch fault bits the port detects outside the core (MRS_FAULT_STORE, MRS_FAULT_RESET after mrs_init); a
 * critical bit puts the core in FAULT at the next step. */
void mrs_flag_faults(mrs_state_t *s, uint16_t bits);
/* Helpers shared with tests and the port. */
float mrs_viscous_force_N(const mrs_params_t *p, float speed_m_s);
float mrs_current_for_yield_A(const mrs_params_t *p, float yield_N);
float mrs_lut_current_A(const mrs_lut_t *lut, float v0_m_s, float mass_kg);
int mrs_lut_valid(const mrs_lut_t *lut);

#endif
