/* mrseat-node: the host firmware executable. The controller core behind mrs_node (port/common) on a CAN
 * bus: UDP datagrams on 127.0.0.1 (one Linux struct can_frame each, little-endian; the SIL bench) or a
 * SocketCAN interface. Lockstep by default (one step per SYNC), or free-running at CTL_RATE_HZ.
 *
 *   mrseat-node --bus udp:LOCAL_PORT:PEER_PORT | --bus socketcan:IFNAME --store FILE
 *               [--free-run] [--idle-timeout S] [--max-ticks N]
 *
 * --store FILE: the parameter set and TTC table as the board keeps them in flash, the store image of
 * port/common/mrs_store.h (written by host/mrseat/link/store.py), read by the board's own mrs_store_load_why. An
 * erased image (0xFF) runs on the generated defaults and MRS_LUT, as a fresh board does. An image it refuses (a
 * bad CRC, magic, version, table CRC, value, range, params CRC or table) is refused whole, as the board does:
 * the node runs on the generated defaults and MRS_LUT with MRS_FAULT_STORE set after mrs_init (not critical:
 * it is in STATUS, the mode is not FAULT), says why on stderr, and its JSON line carries "store" (the status
 * name), "store_reason" and the CRCs of the set and table in force. A file that cannot be read, or is larger
 * than a sector, is not a store image: exit 2.
 *
 * Exits 0 with one JSON line of counters on stdout after --idle-timeout seconds without a frame, after
 * --max-ticks steps, or on SIGTERM/SIGINT; 2 on a bad command line or store file; 1 when the bus cannot be
 * opened or fails. No heap of its own: every buffer is fixed. */
#define _POSIX_C_SOURCE 200809L

#include <ctype.h>
#include <errno.h>
#include <inttypes.h>
#include <poll.h>
#include <signal.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>
#include <unistd.h>

#include <arpa/inet.h>
#include <netinet/in.h>
#include <sys/socket.h>
#include <sys/types.h>

#if defined(__linux__)
#include <linux/can.h>
#include <linux/can/raw.h>
#include <net/if.h>
#endif

#include "mrs_core.h"
#include "mrs_lut.h"
#include "mrs_node.h"
#include "mrs_params.h"
#include "mrs_store.h"

#define EXIT_USAGE 2
#define EXIT_BUS 1

#define WIRE_FRAME_SIZE 16u    /* struct can_frame */
#define RECV_BUFFER_SIZE 2048u /* larger than any frame: an oversize datagram is seen whole, and refused */
#define POLL_SLICE_MS 100      /* a signal between the flag check and poll() is seen this late at most */
#define NS_PER_S 1000000000LL

typedef enum { BUS_NONE = 0, BUS_UDP, BUS_SOCKETCAN } bus_kind_t;

typedef struct {
    bus_kind_t bus;
    uint32_t local_port;
    uint32_t peer_port;
    const char *ifname;
    const char *store_file;
    int free_run;
    int64_t idle_timeout_ns;
    uint32_t max_ticks; /* 0 = no limit */
} options_t;

typedef struct {
    bus_kind_t kind;
    int fd;
    struct sockaddr_in peer;
    int send_error_reported;
} bus_t;

/* Everything large is static: the state, the table and the receive buffer never sit on the stack. */
static mrs_node_t node;
static mrs_lut_t lut;
static mrs_params_t params;
static uint8_t store_image[MRS_STORE_SECTOR_SIZE]; /* the file, at most one flash sector */
static uint8_t rx_buffer[RECV_BUFFER_SIZE];
static volatile sig_atomic_t stop_requested;
static mrs_store_status_t store_status; /* of --store */
static char store_reason[48];           /* mrs_store_reason of a refusal ("" when OK or EMPTY) */

static void on_signal(int signo)
{
    (void)signo;
    stop_requested = 1;
}

static void usage(void)
{
    fprintf(stderr, "usage: mrseat-node --bus udp:LOCAL_PORT:PEER_PORT | --bus socketcan:IFNAME --store FILE\n"
                    "                   [--free-run] [--idle-timeout S] [--max-ticks N]\n");
}

static int64_t now_ns(void)
{
    struct timespec ts;
    (void)clock_gettime(CLOCK_MONOTONIC, &ts);
    return (int64_t)ts.tv_sec * NS_PER_S + (int64_t)ts.tv_nsec;
}

/* ------------------------------------------------------------------ number parsing */

/* An unsigned number in base 10 or 16 that is all of text (no sign, no trailing characters) and <= max. */
static int parse_u32(const char *text, int base, uint32_t max, uint32_t *out)
{
    char *end = NULL;
    unsigned long value;
    if (text == NULL || !isxdigit((unsigned char)text[0])) {
        return -1;
    }
    errno = 0;
    value = strtoul(text, &end, base);
    if (errno != 0 || end == text || *end != '\0' || value > (unsigned long)max) {
        return -1;
    }
    *out = (uint32_t)value;
    return 0;
}

/* Seconds as a positive number up to a million (so the nanoseconds fit an int64). */
static int parse_seconds(const char *text, int64_t *out_ns)
{
    char *end = NULL;
    double value;
    if (text == NULL || text[0] == '\0') {
        return -1;
    }
    errno = 0;
    value = strtod(text, &end);
    if (errno != 0 || end == text || *end != '\0' || !(value > 0.0 && value <= 1e6)) {
        return -1;
    }
    *out_ns = (int64_t)(value * 1e9);
    return (*out_ns > 0) ? 0 : -1;
}

/* ------------------------------------------------------------------ --store FILE */

/* The file into store_image, then mrs_store_load_why into params, *params_crc and lut (the defaults when it
 * refuses the image: *refused = 1). 0, or -1 after the message when the file is not a store image at all. */
static int load_store(const char *path, uint32_t *params_crc, int *refused)
{
    size_t size;
    int extra;
    uint16_t bad = 0u;
    FILE *f = fopen(path, "rb");
    *refused = 0;
    if (f == NULL) {
        fprintf(stderr, "%s: cannot open: %s\n", path, strerror(errno));
        return -1;
    }
    size = fread(store_image, 1u, sizeof store_image, f);
    extra = fgetc(f);
    if (ferror(f)) {
        fprintf(stderr, "%s: read error\n", path);
        (void)fclose(f);
        return -1;
    }
    (void)fclose(f);
    if (extra != EOF) {
        fprintf(stderr, "%s: larger than the store sector (%u bytes): not a store image\n", path,
                (unsigned int)MRS_STORE_SECTOR_SIZE);
        return -1;
    }
    store_status = mrs_store_load_why(store_image, (uint32_t)size, &params, params_crc, &lut, &bad);
    if (store_status == MRS_STORE_EMPTY) {
        fprintf(stderr, "%s: erased store image: running on the generated defaults and table\n", path);
    } else if (store_status != MRS_STORE_OK) {
        (void)mrs_store_reason(store_reason, (uint32_t)sizeof store_reason, store_status, bad);
        *refused = 1;
        fprintf(stderr,
                "%s: store image refused by mrs_store_load: %s: running on the generated defaults and table, "
                "STORE flagged (write it with mrseat.link.store)\n",
                path, store_reason);
    }
    return 0;
}

/* ------------------------------------------------------------------ command line */

static int parse_bus(const char *spec, options_t *opt)
{
    if (strncmp(spec, "udp:", 4u) == 0) {
        char ports[32];
        char *colon;
        if (strlen(spec + 4) >= sizeof ports) {
            return -1;
        }
        strcpy(ports, spec + 4);
        colon = strchr(ports, ':');
        if (colon == NULL) {
            return -1;
        }
        *colon = '\0';
        /* LOCAL_PORT 0: an ephemeral port, reported on stderr before "ready" */
        if (parse_u32(ports, 10, 65535u, &opt->local_port) != 0 ||
            parse_u32(colon + 1, 10, 65535u, &opt->peer_port) != 0 || opt->peer_port == 0u) {
            return -1;
        }
        opt->bus = BUS_UDP;
        return 0;
    }
    if (strncmp(spec, "socketcan:", 10u) == 0 && spec[10] != '\0') {
        opt->bus = BUS_SOCKETCAN;
        opt->ifname = spec + 10;
        return 0;
    }
    return -1;
}

static int parse_args(int argc, char **argv, options_t *opt)
{
    int i;
    memset(opt, 0, sizeof *opt);
    opt->idle_timeout_ns = 10LL * NS_PER_S;
    for (i = 1; i < argc; i++) {
        const char *arg = argv[i];
        const char *value = (i + 1 < argc) ? argv[i + 1] : NULL;
        if (strcmp(arg, "--free-run") == 0) {
            opt->free_run = 1;
            continue;
        }
        if (strcmp(arg, "--help") == 0 || strcmp(arg, "-h") == 0) {
            usage();
            exit(0);
        }
        if (strcmp(arg, "--bus") != 0 && strcmp(arg, "--store") != 0 && strcmp(arg, "--idle-timeout") != 0 &&
            strcmp(arg, "--max-ticks") != 0) {
            fprintf(stderr, "mrseat-node: unknown option %s\n", arg);
            return -1;
        }
        if (value == NULL) {
            fprintf(stderr, "mrseat-node: %s needs a value\n", arg);
            return -1;
        }
        i++;
        if (strcmp(arg, "--bus") == 0) {
            if (parse_bus(value, opt) != 0) {
                fprintf(stderr,
                        "mrseat-node: --bus %s: expected udp:LOCAL_PORT:PEER_PORT (ports 0..65535, peer "
                        "1..65535) or socketcan:IFNAME\n",
                        value);
                return -1;
            }
        } else if (strcmp(arg, "--store") == 0) {
            opt->store_file = value;
        } else if (strcmp(arg, "--idle-timeout") == 0) {
            if (parse_seconds(value, &opt->idle_timeout_ns) != 0) {
                fprintf(stderr, "mrseat-node: --idle-timeout %s: expected seconds in (0, 1e6]\n", value);
                return -1;
            }
        } else {
            if (parse_u32(value, 10, 0xFFFFFFFFu, &opt->max_ticks) != 0 || opt->max_ticks == 0u) {
                fprintf(stderr, "mrseat-node: --max-ticks %s: expected an integer 1..4294967295\n", value);
                return -1;
            }
        }
    }
    if (opt->bus == BUS_NONE || opt->store_file == NULL) {
        fprintf(stderr, "mrseat-node: --bus and --store are required\n");
        return -1;
    }
    return 0;
}

/* ------------------------------------------------------------------ bus */

static int open_udp(bus_t *bus, const options_t *opt)
{
    struct sockaddr_in local;
    socklen_t local_len = (socklen_t)sizeof local;
    const int rcvbuf = 1 << 22;
    bus->fd = socket(AF_INET, SOCK_DGRAM, 0);
    if (bus->fd < 0) {
        fprintf(stderr, "mrseat-node: udp: socket: %s\n", strerror(errno));
        return -1;
    }
    /* a burst of frames must not be dropped while a step runs (capped by net.core.rmem_max) */
    (void)setsockopt(bus->fd, SOL_SOCKET, SO_RCVBUF, &rcvbuf, (socklen_t)sizeof rcvbuf);
    /* loopback only: the frames carry no authentication */
    memset(&local, 0, sizeof local);
    local.sin_family = AF_INET;
    local.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
    local.sin_port = htons((uint16_t)opt->local_port);
    if (bind(bus->fd, (const struct sockaddr *)&local, (socklen_t)sizeof local) != 0) {
        fprintf(stderr, "mrseat-node: udp: cannot bind 127.0.0.1:%" PRIu32 ": %s\n", opt->local_port, strerror(errno));
        (void)close(bus->fd);
        return -1;
    }
    if (opt->local_port == 0u) {
        if (getsockname(bus->fd, (struct sockaddr *)&local, &local_len) != 0) {
            fprintf(stderr, "mrseat-node: udp: getsockname: %s\n", strerror(errno));
            (void)close(bus->fd);
            return -1;
        }
        fprintf(stderr, "mrseat-node: bound udp 127.0.0.1:%u\n", (unsigned int)ntohs(local.sin_port));
    }
    memset(&bus->peer, 0, sizeof bus->peer);
    bus->peer.sin_family = AF_INET;
    bus->peer.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
    bus->peer.sin_port = htons((uint16_t)opt->peer_port);
    bus->kind = BUS_UDP;
    return 0;
}

#if defined(__linux__)
static int open_socketcan(bus_t *bus, const char *ifname)
{
    struct sockaddr_can addr;
    unsigned int index;
    if (strlen(ifname) >= (size_t)IF_NAMESIZE) {
        fprintf(stderr, "mrseat-node: socketcan: interface name '%s' longer than %d characters\n", ifname,
                IF_NAMESIZE - 1);
        return -1;
    }
    index = if_nametoindex(ifname);
    if (index == 0u) {
        fprintf(stderr,
                "mrseat-node: socketcan: no network interface '%s' (%s); a virtual one: "
                "ip link add dev %s type vcan && ip link set up %s\n",
                ifname, strerror(errno), ifname, ifname);
        return -1;
    }
    bus->fd = socket(PF_CAN, SOCK_RAW, CAN_RAW);
    if (bus->fd < 0) {
        fprintf(stderr, "mrseat-node: socketcan: cannot open a CAN_RAW socket: %s (is the can_raw module loaded?)\n",
                strerror(errno));
        return -1;
    }
    memset(&addr, 0, sizeof addr);
    addr.can_family = AF_CAN;
    addr.can_ifindex = (int)index;
    if (bind(bus->fd, (const struct sockaddr *)&addr, (socklen_t)sizeof addr) != 0) {
        fprintf(stderr, "mrseat-node: socketcan: cannot bind to '%s': %s (is it a CAN interface?)\n", ifname,
                strerror(errno));
        (void)close(bus->fd);
        return -1;
    }
    bus->kind = BUS_SOCKETCAN;
    return 0;
}
#endif

/* struct can_frame: can_id u32, len u8, 3 padding bytes, data[8]. UDP carries it little-endian (the bench's
 * fixed format); SocketCAN in the host's byte order (the kernel ABI). */
static void frame_from_wire(const uint8_t *b, bus_kind_t kind, mrs_frame_t *f)
{
    if (kind == BUS_UDP) {
        f->id = (uint32_t)b[0] | ((uint32_t)b[1] << 8) | ((uint32_t)b[2] << 16) | ((uint32_t)b[3] << 24);
    } else {
        memcpy(&f->id, b, sizeof f->id);
    }
    f->len = b[4];
    memcpy(f->data, b + 8, sizeof f->data);
}

static void frame_to_wire(const mrs_frame_t *f, bus_kind_t kind, uint8_t *b)
{
    memset(b, 0, WIRE_FRAME_SIZE);
    if (kind == BUS_UDP) {
        b[0] = (uint8_t)(f->id & 0xFFu);
        b[1] = (uint8_t)((f->id >> 8) & 0xFFu);
        b[2] = (uint8_t)((f->id >> 16) & 0xFFu);
        b[3] = (uint8_t)((f->id >> 24) & 0xFFu);
    } else {
        memcpy(b, &f->id, sizeof f->id);
    }
    b[4] = f->len;
    memcpy(b + 8, f->data, sizeof f->data);
}

/* 1 = a frame, 2 = a datagram that is not a frame (wrong size), 0 = nothing queued, -1 = the bus failed. */
static int bus_recv(bus_t *bus, mrs_frame_t *f)
{
    for (;;) {
        const ssize_t got = recv(bus->fd, rx_buffer, sizeof rx_buffer, MSG_DONTWAIT);
        if (got < 0) {
            /* ECONNREFUSED: the ICMP answer to an earlier datagram nobody listened to; reading clears it */
            if (errno == EINTR || errno == ECONNREFUSED) {
                continue;
            }
            if (errno == EAGAIN || errno == EWOULDBLOCK) {
                return 0;
            }
            fprintf(stderr, "mrseat-node: receive failed: %s\n", strerror(errno));
            return -1;
        }
        if ((size_t)got != WIRE_FRAME_SIZE) {
            return 2;
        }
        frame_from_wire(rx_buffer, bus->kind, f);
        return 1;
    }
}

/* A lost frame is the receiver's business (it counts gaps): send errors are reported once, not fatal. */
static void bus_send(bus_t *bus, const mrs_frame_t *f)
{
    uint8_t wire[WIRE_FRAME_SIZE];
    ssize_t sent;
    int attempt;
    frame_to_wire(f, bus->kind, wire);
    for (attempt = 0; attempt < 3; attempt++) {
        if (bus->kind == BUS_UDP) {
            sent =
                sendto(bus->fd, wire, sizeof wire, 0, (const struct sockaddr *)&bus->peer, (socklen_t)sizeof bus->peer);
        } else {
            sent = write(bus->fd, wire, sizeof wire);
        }
        if (sent == (ssize_t)sizeof wire) {
            return;
        }
        if (sent >= 0 || (errno != EINTR && errno != ECONNREFUSED)) {
            break;
        }
    }
    if (!bus->send_error_reported) {
        fprintf(stderr, "mrseat-node: send failed: %s (further send errors are not reported)\n",
                sent < 0 ? strerror(errno) : "short write");
        bus->send_error_reported = 1;
    }
}

/* ------------------------------------------------------------------ main loop */

/* One control step and its frames; 1 when --max-ticks is reached. */
static int step_and_send(bus_t *bus, const options_t *opt)
{
    mrs_frame_t out[MRS_NODE_MAX_OUT];
    const uint32_t count = mrs_node_step(&node, out, MRS_NODE_MAX_OUT);
    uint32_t k;
    for (k = 0u; k < count; k++) {
        bus_send(bus, &out[k]);
    }
    return opt->max_ticks != 0u && node.stats.steps >= opt->max_ticks;
}

typedef enum { EXIT_IDLE = 0, EXIT_MAX_TICKS, EXIT_SIGNAL, EXIT_ERROR } exit_reason_t;

static exit_reason_t run_lockstep(bus_t *bus, const options_t *opt, uint32_t *bad_datagrams)
{
    struct pollfd pfd;
    int64_t last_rx = now_ns();
    pfd.fd = bus->fd;
    pfd.events = POLLIN;
    for (;;) {
        int64_t idle_left;
        int timeout_ms;
        int ready;
        int got;
        mrs_frame_t frame;
        if (stop_requested) {
            return EXIT_SIGNAL;
        }
        idle_left = opt->idle_timeout_ns - (now_ns() - last_rx);
        if (idle_left <= 0) {
            return EXIT_IDLE;
        }
        timeout_ms = (idle_left >= (int64_t)POLL_SLICE_MS * 1000000LL) ? POLL_SLICE_MS
                                                                       : (int)((idle_left + 999999LL) / 1000000LL);
        pfd.revents = 0;
        ready = poll(&pfd, 1u, timeout_ms);
        if (ready < 0) {
            if (errno == EINTR) {
                continue;
            }
            fprintf(stderr, "mrseat-node: poll failed: %s\n", strerror(errno));
            return EXIT_ERROR;
        }
        if (ready == 0) {
            continue;
        }
        while ((got = bus_recv(bus, &frame)) > 0) {
            last_rx = now_ns();
            if (got == 2) {
                *bad_datagrams = *bad_datagrams + 1u;
            } else if (mrs_node_receive(&node, &frame) == 1 && step_and_send(bus, opt)) {
                return EXIT_MAX_TICKS;
            }
            if (stop_requested) {
                return EXIT_SIGNAL;
            }
        }
        if (got < 0) {
            return EXIT_ERROR;
        }
    }
}

static void timespec_add_ns(struct timespec *t, int64_t ns)
{
    int64_t total = (int64_t)t->tv_nsec + ns;
    t->tv_sec += (time_t)(total / NS_PER_S);
    t->tv_nsec = (long)(total % NS_PER_S);
}

static exit_reason_t run_free(bus_t *bus, const options_t *opt, uint32_t *bad_datagrams)
{
    /* the rate the core runs at: its own checked copy (the defaults when the set was refused) */
    const double rate_hz = (double)node.core.p.ctl_rate_hz;
    const int64_t period_ns = (rate_hz > 0.0) ? (int64_t)(1e9 / rate_hz) : NS_PER_S / 2000;
    int64_t last_rx = now_ns();
    struct timespec next;
    (void)clock_gettime(CLOCK_MONOTONIC, &next);
    for (;;) {
        int got;
        int rc;
        int64_t now;
        mrs_frame_t frame;
        if (stop_requested) {
            return EXIT_SIGNAL;
        }
        /* whatever arrived since the last tick; SYNC carries no meaning here */
        while ((got = bus_recv(bus, &frame)) > 0) {
            last_rx = now_ns();
            if (got == 2) {
                *bad_datagrams = *bad_datagrams + 1u;
            } else {
                (void)mrs_node_receive(&node, &frame);
            }
        }
        if (got < 0) {
            return EXIT_ERROR;
        }
        now = now_ns();
        if (now - last_rx >= opt->idle_timeout_ns) {
            return EXIT_IDLE;
        }
        if (step_and_send(bus, opt)) {
            return EXIT_MAX_TICKS;
        }
        timespec_add_ns(&next, period_ns);
        /* more than a period late (a stall): skip the missed ticks instead of running them in a burst */
        if ((int64_t)next.tv_sec * NS_PER_S + (int64_t)next.tv_nsec < now_ns() - period_ns) {
            (void)clock_gettime(CLOCK_MONOTONIC, &next);
        }
        do {
            rc = clock_nanosleep(CLOCK_MONOTONIC, TIMER_ABSTIME, &next, NULL);
        } while (rc == EINTR && !stop_requested);
    }
}

int main(int argc, char **argv)
{
    static const char *const reasons[] = {"idle", "max-ticks", "signal", "error"};
    options_t opt;
    bus_t bus;
    struct sigaction action;
    uint32_t params_crc = 0u;
    uint32_t bad_datagrams = 0u;
    int refused = 0;
    exit_reason_t reason;
    mrs_node_stats_t st;

    if (parse_args(argc, argv, &opt) != 0) {
        usage();
        return EXIT_USAGE;
    }
    if (load_store(opt.store_file, &params_crc, &refused) != 0) {
        return EXIT_USAGE;
    }
    mrs_node_init(&node, &params, params_crc, &lut);
    if (refused) {
        mrs_flag_faults(&node.core, MRS_FAULT_STORE); /* after init: in the first STATUS */
    }

    memset(&bus, 0, sizeof bus);
    bus.fd = -1;
    if (opt.bus == BUS_UDP) {
        if (open_udp(&bus, &opt) != 0) {
            return EXIT_BUS;
        }
    } else {
#if defined(__linux__)
        if (open_socketcan(&bus, opt.ifname) != 0) {
            return EXIT_BUS;
        }
#else
        fprintf(stderr, "mrseat-node: --bus socketcan is not available on this system (Linux only)\n");
        return EXIT_USAGE;
#endif
    }

    /* no SA_RESTART: poll() and clock_nanosleep() return on the signal and the loop sees the flag */
    memset(&action, 0, sizeof action);
    action.sa_handler = on_signal;
    (void)sigemptyset(&action.sa_mask);
    action.sa_flags = 0;
    (void)sigaction(SIGTERM, &action, NULL);
    (void)sigaction(SIGINT, &action, NULL);

    fprintf(stderr, "mrseat-node: ready\n");
    (void)fflush(stderr);

    reason = opt.free_run ? run_free(&bus, &opt, &bad_datagrams) : run_lockstep(&bus, &opt, &bad_datagrams);
    (void)close(bus.fd);

    mrs_node_stats(&node, &st);
    printf("{\"steps\":%" PRIu32 ",\"rx_frames\":%" PRIu32 ",\"rx_crc_errors\":%" PRIu32 ",\"rx_bad_length\":%" PRIu32
           ",\"rx_ignored\":%" PRIu32 ",\"rx_lost\":%" PRIu32 ",\"tx_command\":%" PRIu32 ",\"tx_status\":%" PRIu32
           ",\"sensors_missed\":%" PRIu32 ",\"aux_missed\":%" PRIu32 ",\"bad_datagrams\":%" PRIu32
           ",\"exit\":\"%s\",\"store\":\"%s\",\"store_reason\":\"%s\""
           ",\"params_crc\":%" PRIu32 ",\"lut_crc\":%" PRIu32 "}\n",
           st.steps, st.rx_frames, st.rx_crc_errors, st.rx_bad_length, st.rx_ignored, st.rx_lost, st.tx_command,
           st.tx_status, st.sensors_missed, st.aux_missed, bad_datagrams, reasons[reason],
           mrs_store_status_name(store_status), store_reason, mrs_params_crc(&node.core.p),
           node.core.lut != NULL ? node.core.lut->crc : 0u);
    (void)fflush(stdout);
    return (reason == EXIT_ERROR) ? EXIT_BUS : 0;
}
