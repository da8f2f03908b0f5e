/* SLCAN (Lawicel CAN232/CANUSB ASCII protocol): classic CAN frames carried as text lines on a serial link,
 * what the board speaks on its USART and python-can's "slcan" interface speaks on the other end
 * (hil/mrseat_hil/bus.py, slcan+tcp://). A byte-at-a-time decoder of the host's lines and an encoder of the
 * node's frames. Port-independent: no I/O, no heap, no globals (the port owns one mrs_slcan_t).
 *
 * Lines end with '\r'; '\n' is ignored anywhere (a terminal's "\r\n"). Host to board:
 *   tIIIL<data>          standard data frame: 3 hex digits of id (<= 0x7FF), DLC '0'..'8', exactly 2*DLC hex
 *                        digits of data (upper or lower case)
 *   TIIIIIIIIL<data>     extended data frame: 8 hex digits of id (<= 0x1FFFFFFF); the frame gets
 *                        id | MRS_SLCAN_EFF_FLAG, so mrs_node_receive drops it (id > 0x7FF)
 *   rIIIL, RIIIIIIIIL    remote frames: id | MRS_SLCAN_RTR_FLAG (and | MRS_SLCAN_EFF_FLAG for 'R'), len = DLC,
 *                        no data (zeros)
 *   O, C                 open / close the channel                                      -> "\r"
 *   S0..S8               CAN bitrate 10k..1M (accepted, the bus rate is the board's)    -> "\r"
 *   sXXYY                BTR0/BTR1 in hex (accepted, ignored)                           -> "\r"
 *   V, N, F              version, serial number, status flags        -> "V1013\r", "NMRS1\r", "F00\r"
 *   Z0, Z1               timestamps off / on (accepted; lines never carry a timestamp)  -> "\r"
 *   (empty line)         nothing
 * A valid frame line gives the frame and no reply. Anything else, a malformed frame line, a line longer
 * than MRS_SLCAN_LINE_MAX (the rest is discarded up to the next '\r') and a frame while the channel is closed
 * are answered with BEL ("\a"). python-can reads a reply as a line ending in '\r' or '\a' and only decodes
 * lines starting with t T x r R d D b B, so none of these replies is mistaken for a frame.
 *
 * Board to host: "tIIIL<data>\r" (mrs_slcan_encode), upper-case hex, as a Lawicel adapter sends. */
#ifndef MRS_SLCAN_H
#define MRS_SLCAN_H

#include <stdint.h>

#include "mrs_node.h"

/* The longest valid line without its '\r': 'T' + 8 id + 1 DLC + 16 data. */
#define MRS_SLCAN_LINE_MAX 26u
/* The longest reply ("V1013\r") and the longest encoded frame ('t' + 3 + 1 + 16 + '\r'). */
#define MRS_SLCAN_REPLY_MAX 6u
#define MRS_SLCAN_ENCODE_MAX 22u

/* Flags of mrs_frame_t.id for what is not a standard data frame (the SocketCAN values). */
#define MRS_SLCAN_EFF_FLAG 0x80000000u
#define MRS_SLCAN_RTR_FLAG 0x40000000u

/* What mrs_slcan_feed produced. */
#define MRS_SLCAN_NONE 0
#define MRS_SLCAN_FRAME 1
#define MRS_SLCAN_REPLY 2

/* Every non-empty line ended by '\r' is counted in lines and in exactly one of the five others:
 * lines == frames + commands + errors + overflows + rejected_closed. */
typedef struct {
    uint32_t lines;
    uint32_t frames;          /* frame lines delivered (channel open) */
    uint32_t commands;        /* accepted commands (O C S s V N F Z) */
    uint32_t errors;          /* malformed lines: unknown command, bad frame syntax, id or DLC out of range */
    uint32_t overflows;       /* lines longer than MRS_SLCAN_LINE_MAX */
    uint32_t rejected_closed; /* valid frame lines while the channel is closed */
} mrs_slcan_stats_t;

typedef struct {
    char line[MRS_SLCAN_LINE_MAX];
    uint8_t len;        /* characters in line (0..MRS_SLCAN_LINE_MAX) */
    uint8_t discarding; /* 1 while the rest of an overlong line is skipped */
    uint8_t open;       /* 1 after 'O', 0 after 'C' (and at init) */
    mrs_slcan_stats_t stats;
} mrs_slcan_t;

/* An empty line buffer, the channel closed, the counters zero. NULL: nothing is done. */
void mrs_slcan_init(mrs_slcan_t *s);

/* Feed one received byte. Returns MRS_SLCAN_FRAME (the frame of a complete line in *frame),
 * MRS_SLCAN_REPLY (reply[0..*reply_len-1] to send back; not NUL-terminated) or MRS_SLCAN_NONE (*reply_len
 * is 0). *frame is written only for MRS_SLCAN_FRAME. A reply longer than reply_size is not written
 * (MRS_SLCAN_NONE; the command still takes effect): MRS_SLCAN_REPLY_MAX always fits.
 * Any NULL pointer: nothing is done, MRS_SLCAN_NONE. */
int mrs_slcan_feed(mrs_slcan_t *s, uint8_t byte, mrs_frame_t *frame, char *reply, uint32_t reply_size,
                   uint32_t *reply_len);

/* "tIIIL<data>\r" of a standard data frame (id <= 0x7FF, no flag, len <= 8) into out[0..size-1], upper-case
 * hex, no NUL. Returns the length written (6 + 2 * len), 0 when it does not fit in size, when the frame is
 * not a standard data frame, or for a NULL pointer. */
uint32_t mrs_slcan_encode(const mrs_frame_t *f, char *out, uint32_t size);

#endif
