/* Host helpers exported by build/host/libmrseat.so (see mrs_host.c), used by host/mrseat/control/cimpl.py.
 * The library also exports everything of core, gen and port/common, among them the store reader of
 * mrs_store.h (mrs_store_load, mrs_store_size, mrs_store_table_crc, mrs_store_status_name), bound by
 * cimpl.store_load. */
#ifndef MRS_HOST_H
#define MRS_HOST_H

#include <stddef.h>
#include <stdint.h>

#include "mrs_core.h"
#include "mrs_node.h"
#include "mrs_store.h"

/* One row of the layout table: the compiler's sizeof/offsetof of a struct the ctypes binding mirrors. */
typedef struct {
    const char *type;  /* struct name */
    const char *field; /* field name, or NULL for the row carrying sizeof the struct */
    uint32_t offset;
    uint32_t size;
} mrs_host_field_t;

/* sizeof(mrs_state_t): the binding keeps the state as an opaque buffer of this size. */
size_t mrs_state_size(void);
/* sizeof(mrs_node_t): the binding keeps the node (firmware/port/common/mrs_node.h) as an opaque buffer too. */
size_t mrs_node_size(void);
/* mrs_init from the generated defaults, their CRC and the generated lookup table MRS_LUT. */
void mrs_host_init_defaults(mrs_state_t *s);
/* &MRS_LUT */
const mrs_lut_t *mrs_host_lut(void);
/* The layout table and its number of rows. */
const mrs_host_field_t *mrs_host_layout(uint32_t *count);

#endif
