#!/usr/bin/env bash
# Create and bring up a virtual SocketCAN interface (default vcan0) on a real Linux machine.
# Idempotent: an interface that already exists is only brought up.
#
#   sudo hil/vcan-up.sh            # vcan0
#   sudo hil/vcan-up.sh vcan1
#
# Without SocketCAN in the kernel (containers, WSL1, some CI sandboxes) this cannot work:
# use the UDP transport instead (bus URL udp://127.0.0.1:PORT).
set -euo pipefail

IFACE="${1:-vcan0}"

die() { echo "vcan-up: $*" >&2; exit 1; }

[[ "$(uname -s)" == Linux ]] || die "SocketCAN needs Linux (this is $(uname -s)); use udp://127.0.0.1:PORT"
command -v ip >/dev/null 2>&1 || die "'ip' (iproute2) not found; install iproute2"

if ip link show dev "$IFACE" >/dev/null 2>&1; then
    ip -o link show dev "$IFACE" | grep -q 'link/can' \
        || die "$IFACE exists but is not a CAN interface ($(ip -o link show dev "$IFACE" | grep -o 'link/[a-z0-9]*'))"
    if ip link show dev "$IFACE" | grep -q '[<,]UP[,>]'; then
        echo "vcan-up: $IFACE already exists and is up"
        exit 0
    fi
    [[ $EUID -eq 0 ]] || die "$IFACE exists but is down; bringing it up needs root: sudo $0 $IFACE"
    ip link set up "$IFACE" || die "could not bring $IFACE up"
    echo "vcan-up: $IFACE brought up"
    exit 0
fi

[[ $EUID -eq 0 ]] || die "creating $IFACE needs root: sudo $0 $IFACE"

if ! grep -qw '^vcan' /proc/modules 2>/dev/null && [[ ! -d /sys/module/vcan ]]; then
    if ! modprobe vcan 2>/dev/null; then
        die "kernel module 'vcan' is missing or cannot be loaded (modprobe vcan failed).
  Install your distribution's extra kernel modules (e.g. linux-modules-extra-\$(uname -r) on
  Ubuntu), or, on a kernel without SocketCAN, use the UDP transport udp://127.0.0.1:PORT."
    fi
fi

ip link add dev "$IFACE" type vcan || die "could not create $IFACE (ip link add dev $IFACE type vcan failed)"
ip link set up "$IFACE" || die "could not bring $IFACE up"
echo "vcan-up: $IFACE created and up"
