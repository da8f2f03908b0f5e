/* Host helpers of the shared library build/host/libmrseat.so (loaded with ctypes by
 * host/mrseat/control/cimpl.py and cnode.py): the sizes of the opaque state and CAN node, initialisation
 * from the generated defaults, and the layout (sizeof/offsetof) of every struct the binding mirrors, so
 * Python checks its ctypes Structures against the compiler's layout instead of trusting them. */
#include "mrs_host.h"

size_t mrs_state_size(void)
{
    return sizeof(mrs_state_t);
}

size_t mrs_node_size(void)
{
    return sizeof(mrs_node_t);
}

/* Start from the generated defaults, their CRC and the generated lookup table. */
void mrs_host_init_defaults(mrs_state_t *s)
{
    mrs_params_t params;
    mrs_params_defaults(&params);
    mrs_init(s, &params, mrs_params_crc(&params), &MRS_LUT);
}

const mrs_lut_t *mrs_host_lut(void)
{
    return &MRS_LUT;
}

#define MRS_STRUCT(T)                     \
    {                                     \
#T, NULL, 0u, (uint32_t)sizeof(T) \
    }
#define MRS_FIELD(T, f)                                                    \
    {                                                                      \
#T, #f, (uint32_t)offsetof(T, f), (uint32_t)sizeof(((T *)NULL)->f) \
    }

static const mrs_host_field_t LAYOUT[] = {
    MRS_STRUCT(mrs_state_t),
    MRS_STRUCT(mrs_inputs_t),
    MRS_FIELD(mrs_inputs_t, load_N),
    MRS_FIELD(mrs_inputs_t, stroke_m),
    MRS_FIELD(mrs_inputs_t, seat_accel_ms2),
    MRS_FIELD(mrs_inputs_t, coil_current_A),
    MRS_FIELD(mrs_inputs_t, bus_voltage_V),
    MRS_FIELD(mrs_inputs_t, sink_rate_m_s),
    MRS_FIELD(mrs_inputs_t, vehicle_mass_kg),
    MRS_FIELD(mrs_inputs_t, fresh),
    MRS_FIELD(mrs_inputs_t, vehicle_flags),
    MRS_STRUCT(mrs_outputs_t),
    MRS_FIELD(mrs_outputs_t, duty),
    MRS_FIELD(mrs_outputs_t, current_cmd_A),
    MRS_FIELD(mrs_outputs_t, yield_cmd_N),
    MRS_FIELD(mrs_outputs_t, force_target_N),
    MRS_FIELD(mrs_outputs_t, v0_est_m_s),
    MRS_FIELD(mrs_outputs_t, mass_est_kg),
    MRS_FIELD(mrs_outputs_t, faults),
    MRS_FIELD(mrs_outputs_t, mode),
    MRS_FIELD(mrs_outputs_t, v0_source),
    MRS_FIELD(mrs_outputs_t, scheme),
    /* mrs_params_t: its field offsets are in the generated MRS_PARAM_META (offsetof per parameter) */
    MRS_STRUCT(mrs_params_t),
    MRS_STRUCT(mrs_lut_t),
    MRS_FIELD(mrs_lut_t, n_v),
    MRS_FIELD(mrs_lut_t, n_m),
    MRS_FIELD(mrs_lut_t, v0_min_m_s),
    MRS_FIELD(mrs_lut_t, v0_step_m_s),
    MRS_FIELD(mrs_lut_t, mass_min_kg),
    MRS_FIELD(mrs_lut_t, mass_step_kg),
    MRS_FIELD(mrs_lut_t, current_A),
    MRS_FIELD(mrs_lut_t, crc),
    MRS_STRUCT(mrs_param_meta_t),
    MRS_FIELD(mrs_param_meta_t, name),
    MRS_FIELD(mrs_param_meta_t, offset),
    MRS_FIELD(mrs_param_meta_t, type),
    MRS_FIELD(mrs_param_meta_t, def),
    MRS_FIELD(mrs_param_meta_t, min),
    MRS_FIELD(mrs_param_meta_t, max),
    MRS_STRUCT(mrs_frame_t),
    MRS_FIELD(mrs_frame_t, id),
    MRS_FIELD(mrs_frame_t, len),
    MRS_FIELD(mrs_frame_t, data),
    MRS_STRUCT(mrs_node_stats_t),
    MRS_FIELD(mrs_node_stats_t, rx_frames),
    MRS_FIELD(mrs_node_stats_t, rx_crc_errors),
    MRS_FIELD(mrs_node_stats_t, rx_bad_length),
    MRS_FIELD(mrs_node_stats_t, rx_ignored),
    MRS_FIELD(mrs_node_stats_t, rx_lost),
    MRS_FIELD(mrs_node_stats_t, steps),
    MRS_FIELD(mrs_node_stats_t, tx_command),
    MRS_FIELD(mrs_node_stats_t, tx_status),
    MRS_FIELD(mrs_node_stats_t, sensors_missed),
    MRS_FIELD(mrs_node_stats_t, aux_missed),
};

const mrs_host_field_t *mrs_host_layout(uint32_t *count)
{
    *count = (uint32_t)(sizeof LAYOUT / sizeof LAYOUT[0]);
    return LAYOUT;
}
