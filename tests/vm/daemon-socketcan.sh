#!/usr/bin/env bash
# uhp-daemon on real SocketCAN, in the QEMU guest of tools/vm.
#
# Host: builds a static uhp-daemon, runs the simulated robot (`run`, sim
# source, as fast as possible) and turns the raw frames of its MCAP log into
# a candump -L log. Guest: `uhp-daemon echo` subscribes over iceoryx2, then
# `uhp-daemon run` listens on vcan0 while canplayer plays the robot's log on
# the wall clock. Host again: tests/vm/mcaptool.py check compares what came
# back (see its check()): every frame received bit for bit, one complete
# cycle and one estimate per SYNC, the subscriber's estimates identical to
# the logged ones, and a replay of the received frames (in the guest)
# reproducing the live estimates bit for bit.
#
# Usage: tests/vm/daemon-socketcan.sh [CYCLES]   (default 1000: 4 s at 250 Hz)
# Environment: UHP_VM_DAEMON_BIN (a uhp-daemon, static or not; default: build a static one),
# UHP_VM_PYTHON (a python with the `mcap` package; default: a venv in the
# cache), UHP_VM_PERIOD_US (robot cycle, default 4000), UHP_VM_SMP (guest
# CPUs, default 1), UHP_VM_TIMEOUT (QEMU bound, default 300 s),
# UHP_VM_KEEP=1 (keep the work directory), CARGO_TARGET_DIR.
# Exit: 0 pass, 1 fail, 3 cannot run here (the mcap package cannot be
# installed: no PyPI), 124/125 from tools/vm/run-guest.sh.
set -euo pipefail

repo="$(cd "$(dirname "${BASH_SOURCE[0]}")/../.." && pwd)"
cycles="${1:-1000}"
[[ "$cycles" =~ ^[1-9][0-9]*$ ]] || { echo "daemon-socketcan: CYCLES must be a positive integer" >&2; exit 2; }
period_us="${UHP_VM_PERIOD_US:-4000}"
[[ "$period_us" =~ ^[1-9][0-9]*$ ]] || { echo "daemon-socketcan: UHP_VM_PERIOD_US must be a positive integer" >&2; exit 2; }
cache="${UHP_VM_CACHE:-$HOME/.cache/uhp-vm}"
log() { echo "daemon-socketcan: $*" >&2; }
fail() { log "FAIL: $*"; exit 1; }

work="$(mktemp -d /tmp/uhp-vm-daemon.XXXXXX)"
if [[ "${UHP_VM_KEEP:-0}" == 1 ]]; then log "work directory $work"; else trap 'rm -rf "$work"' EXIT; fi
share="$work/share"
mkdir -p "$share/out"

# --- the daemon (the guest has no libraries of its own) ----------------------
bin="${UHP_VM_DAEMON_BIN:-}"
if [[ -z "$bin" ]]; then
    tdir="${CARGO_TARGET_DIR:-$repo/target}"
    log "building a static uhp-daemon (target dir $tdir)"
    # The explicit --target keeps crt-static off the build scripts.
    (cd "$repo" && RUSTFLAGS="-C target-feature=+crt-static" \
        cargo build --release --target x86_64-unknown-linux-gnu -p uhp-daemon) >&2 \
        || fail "cargo build of the static uhp-daemon failed"
    bin="$tdir/x86_64-unknown-linux-gnu/release/uhp-daemon"
fi
[[ -x "$bin" ]] || fail "no uhp-daemon binary at $bin"
# A dynamically linked daemon (the suite passes its release build, which
# saves a second cold build) brings its loader and libraries along, at the
# paths ldd gives; the guest copies them into its root before running it.
# ldd's output is read whole first: `ldd | grep -q` under pipefail fails
# whenever grep exits before ldd has written everything (SIGPIPE).
deps=$(ldd "$bin" 2>&1 || true)
if grep -q '=>' <<<"$deps"; then
    for lib in $(grep -o '/[^ ]*' <<<"$deps"); do
        mkdir -p "$share/sysroot$(dirname "$lib")"
        cp -L "$lib" "$share/sysroot$lib" || fail "cannot copy $lib for the guest"
    done
    log "dynamically linked daemon: $(ls -R "$share/sysroot" | grep -c '\.so') libraries for the guest"
fi
for sub in run echo check-config; do
    "$bin" help "$sub" >/dev/null 2>&1 || fail "uhp-daemon has no '$sub' subcommand (this test needs run, echo, check-config)"
done
# Debug info makes it 6x larger; 9p reads it slowly in the guest.
strip -o "$share/uhp-daemon" "$bin" 2>/dev/null || cp "$bin" "$share/uhp-daemon"

# --- python with mcap, for reading the daemon's MCAP logs --------------------
py="${UHP_VM_PYTHON:-}"
if [[ -z "$py" ]]; then
    venv="$cache/venv"
    if ! "$venv/bin/python" -c 'import mcap' 2>/dev/null; then
        log "creating $venv with the mcap package"
        python3 -m venv "$venv" || fail "python3 -m venv failed (install python3-venv)"
        if ! "$venv/bin/pip" install -q 'mcap>=1.1' >&2; then
            log "cannot run: pip could not install the mcap package (no PyPI?)"
            exit 3
        fi
    fi
    py="$venv/bin/python"
fi
"$py" -c 'import mcap' || fail "$py cannot import mcap"
tool="$repo/tests/vm/mcaptool.py"

# --- the simulated robot's frames ---------------------------------------------
# The same [bus] and [mapping] (the defaults) on both sides; unique service
# names, since other processes on the host may use iceoryx2 too.
cp "$repo/config/uhp.dbc" "$share/uhp.dbc"
cp "$repo/config/uhp.dbc" "$work/uhp.dbc"
tag="uhp-vm-$$-$RANDOM"
# The guest's CPU is emulated and its clock follows the host's: a busy host
# stalls the whole guest (measured: up to 72 ms at load 10 on 2 cores), so a
# cycle's frames can arrive that late after its SYNC. A real bus has no such
# stalls. Here a cycle closes when complete or at the next SYNC; the timeout
# (for a cycle whose frames are lost), the silent-bus threshold and the
# estimator's restart gap are 0.5-1 s. The robot runs at 250 Hz by default
# so that the emulated CPU keeps up with it.
bus="[bus]
period_us = $period_us
cycle_timeout_us = 500000
silent_after_ms = 1000
[estimator]
max_gap = 1.0"
cat > "$work/robot.toml" <<EOF
[source]
kind = "sim"
[sim]
seed = 11
sample_period = $(awk "BEGIN { print $period_us / 1e6 }")
$bus
[outputs]
service = "$tag-robot"
mcap_dir = "$work/robot"
EOF
duration="$(awk "BEGIN { printf \"%.6f\", $cycles * $period_us / 1e6 }")"
"$bin" run --config "$work/robot.toml" --fast --quiet --duration "$duration" \
    || fail "the simulated robot run failed"
"$py" "$tool" candump --iface can0 "$work"/robot/*.mcap > "$share/robot.log" \
    || fail "cannot turn the robot's MCAP into a candump log"
sent_cycles="$(grep -c ' 080#' "$share/robot.log" || true)"
[[ "$sent_cycles" == "$cycles" ]] || fail "the robot run made $sent_cycles cycles, expected $cycles"
log "robot log: $(wc -l < "$share/robot.log") frames, $cycles cycles"

cat > "$share/vm.toml" <<EOF
[source]
kind = "socketcan"
interface = "vcan0"
rx_buffer_bytes = 8388608   # the emulated CPU may fall behind (9000 frames of backlog seen at 1 kHz)
$bus
[outputs]
service = "$tag"
subscriber_buffer = $((cycles + 64))  # echo may lag behind: it loses nothing
mcap_dir = "/tmp/mcap"
flush_ms = 200
status_ms = 1000
EOF

# --- the guest -------------------------------------------------------------
cat > "$share/guest.sh" <<'GUEST'
set -eu
n="$1"
say() { echo "guest: $*"; }
up() { cut -d' ' -f1 /proc/uptime; }
# wait_for WHAT PID CONDITION: poll for 30 s while PID lives.
wait_for() {
    i=0
    until sh -c "$3"; do
        kill -0 "$2" 2>/dev/null || { say "process $2 died before $1"; return 1; }
        i=$((i + 1))
        [ "$i" -lt 600 ] || { say "timed out waiting for $1"; return 1; }
        sleep 0.05
    done
}
out=/mnt/share/out
finish() {
    cp /tmp/w/*.out /tmp/w/*.err "$out/" 2>/dev/null || true
    cp /tmp/mcap/*.mcap "$out/" 2>/dev/null || true
}
trap finish EXIT
mkdir -p /tmp/w /tmp/mcap
cd /tmp/w
if [ -d /mnt/share/sysroot ]; then cp -r /mnt/share/sysroot/. /; fi
cp /mnt/share/uhp-daemon /mnt/share/vm.toml /mnt/share/uhp.dbc /mnt/share/robot.log .
# SO_RCVBUF is capped at rmem_max.
sysctl -qw net.core.rmem_max=16777216
./uhp-daemon check-config vm.toml

./uhp-daemon echo --config vm.toml -n "$n" --timeout 60 > echo.out 2> echo.err &
echo_pid=$!
# The subscriber exists before the daemon publishes: its node's two iceoryx2
# ports (subscriber, listener) are registered.
wait_for "the subscriber's iceoryx2 ports" "$echo_pid" \
    '[ "$(ls /tmp/iceoryx2/nodes/*/ 2>/dev/null | grep -c port_tag)" -ge 2 ]'

./uhp-daemon run --config vm.toml > run.out 2> run.err &
run_pid=$!
# procfs lists "(vcan0: no entry)" until a socket has a receiver there.
wait_for "the daemon's CAN socket on vcan0" "$run_pid" \
    'grep -h vcan0 /proc/net/can/rcvlist_all | grep -qv "no entry"'

t0=$(up)
# canplayer stands in for the bus hardware, which no scheduler delays: at
# nice 0 it waits for the CPU for milliseconds (measured: 9 % of cycles
# closed on timeout); at nice -20 it preempts the daemon as a bus would.
sh -c 'renice -n -20 -p $$ >/dev/null && exec canplayer -I robot.log vcan0=can0'
t1=$(up)
say "canplayer sent $(wc -l < robot.log) frames in $(echo "$t0 $t1" | awk '{printf "%.2f", $2 - $1}') s"
rc=0
wait "$echo_pid" || rc=$?
t2=$(up)
say "subscriber done $(echo "$t1 $t2" | awk '{printf "%.2f", $2 - $1}') s after the last frame (rc $rc)"
kill -TERM "$run_pid"
run_rc=0
wait "$run_pid" || run_rc=$?
tail -n 3 run.err
[ "$rc" = 0 ] || { say "echo failed:"; cat echo.err; exit 1; }
[ "$run_rc" = 0 ] || { say "uhp-daemon run exited $run_rc:"; cat run.err; exit 1; }
# The received frames again, from the daemon's own log, as fast as possible.
mkdir -p /tmp/replay "$out/replay"
./uhp-daemon replay --config vm.toml --fast --quiet --mcap-dir /tmp/replay /tmp/mcap
cp /tmp/replay/*.mcap "$out/replay/"
say "ok"
GUEST

log "booting the guest"
"$repo/tools/vm/run-guest.sh" --share "$share" --smp "${UHP_VM_SMP:-1}" --timeout "${UHP_VM_TIMEOUT:-300}" -- sh guest.sh "$cycles" \
    || { rc=$?; log "FAIL: the guest run failed (exit $rc)"; exit "$rc"; }

guest_logs=("$share"/out/*.mcap)
[[ -e "${guest_logs[0]}" ]] || fail "the guest wrote no MCAP log"
replay_logs=("$share"/out/replay/*.mcap)
[[ -e "${replay_logs[0]}" ]] || fail "the replay in the guest wrote no MCAP log"
"$py" "$tool" check --cycles "$cycles" --played "$share/robot.log" --echo "$share/out/echo.out" \
    --guest "${guest_logs[@]}" --replay "${replay_logs[@]}" --reference "$work"/robot/*.mcap \
    || fail "the SocketCAN run does not match what was played"
log "PASS: $cycles cycles of the simulated robot over vcan0 in the guest"
