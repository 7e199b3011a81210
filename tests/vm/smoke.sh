#!/usr/bin/env bash
# Smoke test of the SocketCAN guest: inside it, cangen sends N frames on vcan0
# while candump -L logs them; the host checks that every frame arrived, in
# order, intact.
#
# Usage: tests/vm/smoke.sh [N]   (default 10000)
# Exit: 0 pass, 1 fail, other codes from tools/vm/run-guest.sh (124 timeout,
# 125 guest failure) or build-initramfs.sh (3: no Debian mirror).
set -euo pipefail

repo="$(cd "$(dirname "${BASH_SOURCE[0]}")/../.." && pwd)"
n="${1:-10000}"
[[ "$n" =~ ^[1-9][0-9]*$ ]] || { echo "smoke: N must be a positive integer, got '$n'" >&2; exit 2; }

share="$(mktemp -d /tmp/uhp-vm-smoke.XXXXXX)"
trap 'rm -rf "$share"' EXIT

# Guest side. candump filters on 0x123, stops by itself after N frames or
# 5 s of silence, and writes to tmpfs (9p is slow for many small writes).
cat > "$share/guest.sh" <<'GUEST'
set -eu
n="$1"
sysctl -qw net.core.rmem_max=16777216
candump -L -d -n "$n" -T 5000 -r 16777216 vcan0,123:7FF > /tmp/dump.log 2>/tmp/candump.err &
dump_pid=$!
# Start sending only once candump's receiver is registered on vcan0.
i=0
until cat /proc/net/can/rcvlist_* 2>/dev/null | grep -q vcan0; do
    i=$((i + 1))
    [ "$i" -lt 200 ] || { echo "candump never registered on vcan0"; cat /tmp/candump.err; exit 1; }
    sleep 0.01
done
t0=$(cut -d' ' -f1 /proc/uptime)
cangen vcan0 -I 123 -L 8 -D i -g 0 -n "$n"
t1=$(cut -d' ' -f1 /proc/uptime)
wait "$dump_pid" || { echo "candump failed:"; cat /tmp/candump.err; exit 1; }
t2=$(cut -d' ' -f1 /proc/uptime)
cp /tmp/dump.log /mnt/share/dump.log
cat /tmp/candump.err
echo "guest: cangen sent $n frames in $(echo "$t0 $t1" | awk '{print $2-$1}') s, candump done after $(echo "$t0 $t2" | awk '{print $2-$1}') s"
GUEST

"$repo/tools/vm/run-guest.sh" --share "$share" --timeout "${UHP_VM_TIMEOUT:-120}" -- sh guest.sh "$n"

fail() { echo "smoke: FAIL: $*" >&2; exit 1; }
[[ -f "$share/dump.log" ]] || fail "no dump.log came back from the guest"
got="$(wc -l < "$share/dump.log")"
[[ "$got" == "$n" ]] || fail "candump logged $got frames, cangen sent $n"
bad="$(grep -cvE '^\([0-9]+\.[0-9]{6}\) vcan0 123#[0-9A-F]{16}$' "$share/dump.log" || true)"
[[ "$bad" == 0 ]] || fail "$bad malformed lines, e.g.: $(grep -vE '^\([0-9]+\.[0-9]{6}\) vcan0 123#[0-9A-F]{16}$' "$share/dump.log" | head -n1)"
# cangen -D i puts a little-endian frame counter in the payload: frame k
# carries k, so a lost, duplicated or reordered frame shows here.
seq_err="$(awk '
    function hexval(h,   i, v) { v = 0; for (i = 1; i <= length(h); i++) v = v * 16 + index("0123456789ABCDEF", substr(h, i, 1)) - 1; return v }
    { data = substr($3, 5); v = 0
      for (b = 7; b >= 0; b--) v = v * 256 + hexval(substr(data, 2 * b + 1, 2))
      if (v != NR - 1) { print "line " NR " carries counter " v ", expected " NR - 1; exit } }' "$share/dump.log")"
[[ -z "$seq_err" ]] || fail "frames out of sequence: $seq_err"
echo "smoke: PASS: $n frames sent on vcan0, all $got logged in order"
