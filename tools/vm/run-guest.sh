#!/usr/bin/env bash
# Boot the SocketCAN test guest under QEMU TCG, run one command in it with
# vcan0 up, and return the command's output and exit code.
#
# Usage: tools/vm/run-guest.sh [--share DIR] [--timeout SECS] [--mem MIB] -- CMD [ARG...]
#   --share DIR    host directory mounted read-write at /mnt/share in the guest
#                  (virtio-9p) and the command's working directory; default: a
#                  fresh temporary directory
#   --timeout SECS wall-clock bound on QEMU (default 120)
#   --mem MIB      guest memory (default 512)
#   --smp N        virtual CPUs (default 1; each is a host thread under TCG)
# The command runs under the guest's busybox sh; its stdout+stderr (second
# serial port) are printed on stdout. The exit code is the command's own,
# or 124 when QEMU timed out, 125 when the guest gave no exit code (boot or
# setup failure: the console log is printed on stderr).
#
# Environment: UHP_VM_CACHE (see build-initramfs.sh), UHP_VM_VERBOSE=1 keeps
# the kernel's boot messages and prints the whole console log on stderr.
set -euo pipefail

here="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
share=""
timeout_s=120
mem=512
smp=1
while [[ $# -gt 0 ]]; do
    case "$1" in
        --share) share="$2"; shift 2 ;;
        --timeout) timeout_s="$2"; shift 2 ;;
        --mem) mem="$2"; shift 2 ;;
        --smp) smp="$2"; shift 2 ;;
        --) shift; break ;;
        *) echo "run-guest: unknown option '$1'" >&2; exit 2 ;;
    esac
done
[[ $# -gt 0 ]] || { echo "run-guest: no command given (usage: run-guest.sh [opts] -- CMD...)" >&2; exit 2; }
command -v qemu-system-x86_64 >/dev/null || { echo "run-guest: qemu-system-x86_64 not installed" >&2; exit 125; }

build="$("$here/build-initramfs.sh")"

runtmp="$(mktemp -d /tmp/uhp-vm-run.XXXXXX)"
trap 'rm -rf "$runtmp"' EXIT
if [[ -z "$share" ]]; then
    share="$runtmp/share"
    mkdir -p "$share"
fi
share="$(cd "$share" && pwd)"
mkdir -p "$share/.uhp-vm"

# The command as a POSIX sh script: each argument single-quoted.
{
    printf 'exec'
    for a in "$@"; do
        printf " '%s'" "${a//\'/\'\\\'\'}"
    done
    printf '\n'
} > "$share/.uhp-vm/cmd"

console="$runtmp/console.log"
output="$runtmp/output.log"
append="console=ttyS0 panic=-1 oops=panic mitigations=off"
[[ "${UHP_VM_VERBOSE:-0}" == 1 ]] || append+=" quiet loglevel=3"

t0=$(date +%s.%N)
set +e
# -nodefaults: no NIC, no display, no disks; the guest has no network at all.
timeout --kill-after=5 "$timeout_s" qemu-system-x86_64 \
    -nodefaults -no-user-config -accel tcg -cpu qemu64 -smp "$smp" -m "$mem" \
    -display none -monitor none -no-reboot \
    -kernel "$build/vmlinux" -initrd "$build/initramfs.cpio" -append "$append" \
    -serial "file:$console" -serial "file:$output" \
    -fsdev "local,id=uhpfs,path=$share,security_model=none" \
    -device "virtio-9p-pci,fsdev=uhpfs,mount_tag=uhp" \
    </dev/null >"$runtmp/qemu.log" 2>&1
qrc=$?
set -e
t1=$(date +%s.%N)
rm -rf "$share/.uhp-vm"

cat "$output" 2>/dev/null || true
ready="$(sed -n 's/^UHP_VM_READY \([0-9.]*\).*/\1/p' "$console" 2>/dev/null | tr -d '\r' | head -n1)"
done_t="$(sed -n 's/^UHP_VM_DONE \([0-9.]*\).*/\1/p' "$console" 2>/dev/null | tr -d '\r' | head -n1)"
rc="$(sed -n 's/^UHP_VM_EXIT=\([0-9]*\).*/\1/p' "$console" 2>/dev/null | tr -d '\r' | head -n1)"
if [[ "${UHP_VM_VERBOSE:-0}" == 1 ]]; then
    echo "---- guest console ----" >&2
    cat "$console" >&2 2>/dev/null || true
fi
printf 'run-guest: wall %.2f s (qemu start to exit); guest uptime at command start %s s, at end %s s\n' \
    "$(awk "BEGIN{print $t1 - $t0}")" "${ready:-?}" "${done_t:-?}" >&2

if [[ $qrc == 124 || $qrc == 137 ]]; then
    echo "run-guest: QEMU timed out after ${timeout_s} s; console tail:" >&2
    tail -n 30 "$console" >&2 2>/dev/null || true
    exit 124
fi
if [[ -z "$rc" ]]; then
    echo "run-guest: the guest gave no exit code (qemu rc $qrc); qemu said:" >&2
    cat "$runtmp/qemu.log" >&2
    echo "---- console tail ----" >&2
    tail -n 40 "$console" >&2 2>/dev/null || true
    exit 125
fi
if [[ $rc == 199 ]]; then
    echo "run-guest: guest setup failed: $(grep -a UHP_VM_SETUP_FAILED "$console" | tr -d '\r')" >&2
    tail -n 20 "$console" >&2
    exit 125
fi
exit "$rc"
