#!/usr/bin/env bash
# Real-SocketCAN tests in a QEMU guest: the smoke test, the daemon test and
# the Rust SocketCAN integration test. The one entry point for the project's
# test command.
#
# Exit: 0 every test ran and passed; 1 a test failed; 3 not checked: a test
# (or the whole suite) could not run on this machine (no QEMU and no way to
# install it, no Debian mirror and no cached guest, no PyPI for the mcap
# package), printed as "NOT CHECKED: <reason>". A suite that did not run is
# never a pass. QEMU runs with TCG, so /dev/kvm is not needed.
#
# Environment: UHP_VM_CACHE (default $HOME/.cache/uhp-vm), UHP_VM_TEST_TIMEOUT
# (bound on each test script, default 900 s; each QEMU run has its own).
set -uo pipefail

repo="$(cd "$(dirname "${BASH_SOURCE[0]}")/../.." && pwd)"
per_test="${UHP_VM_TEST_TIMEOUT:-900}"

tests=(smoke.sh daemon-socketcan.sh rust-socketcan.sh)

not_checked() { echo "NOT CHECKED: socketcan-vm: $*"; echo "socketcan-vm: 0 passed, 0 failed, ${#tests[@]} not checked"; exit 3; }

if ! command -v qemu-system-x86_64 >/dev/null; then
    [[ $(id -u) == 0 ]] || not_checked "qemu-system-x86_64 is missing and installing it needs root"
    command -v apt-get >/dev/null || not_checked "qemu-system-x86_64 is missing and there is no apt-get"
    echo "socketcan-vm: installing qemu-system-x86"
    if ! apt-get update -qq || ! DEBIAN_FRONTEND=noninteractive \
            apt-get install -y -qq --no-install-recommends qemu-system-x86 >/dev/null; then
        not_checked "qemu-system-x86_64 is missing and apt-get could not install qemu-system-x86"
    fi
    export UHP_VM_APT_UPDATED=1
fi

"$repo/tools/vm/build-initramfs.sh" >/dev/null
case $? in
    0) ;;
    3) not_checked "the Debian packages for the guest could not be fetched (no mirror) and none are cached" ;;
    *) echo "socketcan-vm: FAIL: building the guest failed"; exit 1 ;;
esac

passed=0
failed=0
not_checked=0
out="$(mktemp /tmp/uhp-vm-out.XXXXXX)"
trap 'rm -f "$out"' EXIT
for t in "${tests[@]}"; do
    echo "=== socketcan-vm: $t"
    timeout --kill-after=10 "$per_test" "$repo/tests/vm/$t" 2>&1 | tee "$out"
    rc=${PIPESTATUS[0]}
    if [[ $rc == 0 ]]; then
        passed=$((passed + 1))
        echo "=== socketcan-vm: $t ok"
    elif [[ $rc == 3 ]]; then
        # The test said why ("cannot run: ...": a package it needs cannot be fetched).
        not_checked=$((not_checked + 1))
        why="$(grep -m1 -o 'cannot run: .*' "$out" || echo "exit 3")"
        echo "NOT CHECKED: socketcan-vm: $t: $why"
    else
        failed=$((failed + 1))
        [[ $rc == 124 ]] && echo "=== socketcan-vm: $t exceeded ${per_test} s"
        echo "=== socketcan-vm: $t FAILED (exit $rc)"
    fi
done
echo "socketcan-vm: $passed passed, $failed failed, $not_checked not checked"
[[ $failed == 0 ]] || exit 1
[[ $not_checked == 0 ]] || exit 3
