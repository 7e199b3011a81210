#!/usr/bin/env bash
# Real-SocketCAN tests in a QEMU guest: the smoke test, then the daemon test.
# The one entry point for the project's test command.
#
# Prints "SKIPPED: <reason>" and exits 0 only when the tests cannot run on
# this machine (no QEMU and no way to install it, no Debian mirror and no
# cached guest); any other problem fails with a non-zero exit.
#
# Environment: UHP_VM_CACHE (default $HOME/.cache/uhp-vm), UHP_VM_TEST_TIMEOUT
# (bound on each test script, default 900 s; each QEMU run has its own).
set -uo pipefail

repo="$(cd "$(dirname "${BASH_SOURCE[0]}")/../.." && pwd)"
per_test="${UHP_VM_TEST_TIMEOUT:-900}"

skip() { echo "SKIPPED: socketcan-vm: $*"; exit 0; }

if ! command -v qemu-system-x86_64 >/dev/null; then
    [[ $(id -u) == 0 ]] || skip "qemu-system-x86_64 is missing and installing it needs root"
    command -v apt-get >/dev/null || skip "qemu-system-x86_64 is missing and there is no apt-get"
    echo "socketcan-vm: installing qemu-system-x86"
    if ! apt-get update -qq || ! DEBIAN_FRONTEND=noninteractive \
            apt-get install -y -qq --no-install-recommends qemu-system-x86 >/dev/null; then
        skip "qemu-system-x86_64 is missing and apt-get could not install qemu-system-x86"
    fi
    export UHP_VM_APT_UPDATED=1
fi

"$repo/tools/vm/build-initramfs.sh" >/dev/null
case $? in
    0) ;;
    3) skip "the Debian packages for the guest could not be fetched (no mirror) and none are cached" ;;
    *) echo "socketcan-vm: FAIL: building the guest failed"; exit 1 ;;
esac

tests=(smoke.sh daemon-socketcan.sh)
passed=0
failed=0
skipped=0
for t in "${tests[@]}"; do
    echo "=== socketcan-vm: $t"
    timeout --kill-after=10 "$per_test" "$repo/tests/vm/$t"
    rc=$?
    if [[ $rc == 0 ]]; then
        passed=$((passed + 1))
        echo "=== socketcan-vm: $t ok"
    elif [[ $rc == 3 ]]; then
        # The test said why on stderr (a package it needs cannot be fetched).
        skipped=$((skipped + 1))
        echo "SKIPPED: socketcan-vm: $t cannot run here (see the line above)"
    else
        failed=$((failed + 1))
        [[ $rc == 124 ]] && echo "=== socketcan-vm: $t exceeded ${per_test} s"
        echo "=== socketcan-vm: $t FAILED (exit $rc)"
    fi
done
echo "socketcan-vm: $passed passed, $failed failed, $skipped skipped"
[[ $failed == 0 ]]
