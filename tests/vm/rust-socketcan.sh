#!/usr/bin/env bash
# The Rust SocketCAN integration test (crates/uhp-daemon/tests/socketcan.rs)
# in the QEMU guest of tools/vm, on vcan0: every test of that binary, the
# real-bus one (ignored on a host without CAN) included, with
# UHP_TEST_CAN_IFACE=vcan0.
#
# Host: builds the test binary with `cargo test --no-run` (the dev profile:
# after `cargo test` nothing is compiled again) and brings its loader and
# libraries along, as daemon-socketcan.sh does for a dynamic daemon. The
# binary reads the DBC and writes its scratch files at paths fixed when it
# was compiled (CARGO_MANIFEST_DIR, CARGO_TARGET_TMPDIR): the guest creates
# them in its own root. Passes only if the real-bus test ran and passed.
#
# Environment: UHP_VM_CARGO_TEST_ARGS (what selects the test binary, default
# "-p uhp-daemon --test socketcan"; tools/test-all.sh passes "--workspace" to
# take the binary `cargo test --workspace` built), UHP_VM_TIMEOUT (QEMU
# bound, default 300 s), CARGO_TARGET_DIR.
# Exit: 0 pass, 1 fail, 124/125 from tools/vm/run-guest.sh.
set -euo pipefail

repo="$(cd "$(dirname "${BASH_SOURCE[0]}")/../.." && pwd)"
log() { echo "rust-socketcan: $*" >&2; }
fail() { log "FAIL: $*"; exit 1; }
real_bus_test=the_daemon_on_a_real_bus_receives_every_frame_and_estimates_as_the_reference

share="$(mktemp -d /tmp/uhp-vm-rust.XXXXXX)"
trap 'rm -rf "$share"' EXIT

read -r -a args <<<"${UHP_VM_CARGO_TEST_ARGS:--p uhp-daemon --test socketcan}"
cd "$repo"
json="$(cargo test "${args[@]}" --no-run --message-format=json)" || fail "cargo test --no-run ${args[*]} failed"
bin="$(python3 -c '
import json, sys
for line in sys.stdin:
    m = json.loads(line)
    t = m.get("target", {})
    if m.get("reason") == "compiler-artifact" and t.get("kind") == ["test"] and t.get("name") == "socketcan" \
            and m.get("package_id", "").find("uhp-daemon") >= 0 and m.get("executable"):
        print(m["executable"])' <<<"$json" | head -n1)"
[[ -n "$bin" && -x "$bin" ]] || fail "cargo built no socketcan test binary of uhp-daemon (${args[*]})"
target_dir="$(cargo metadata --format-version 1 --no-deps | python3 -c 'import json, sys; print(json.load(sys.stdin)["target_directory"])')"
manifest_dir="$repo/crates/uhp-daemon"
log "test binary $bin"

deps=$(ldd "$bin" 2>&1 || true)
if grep -q '=>' <<<"$deps"; then
    for lib in $(grep -o '/[^ ]*' <<<"$deps"); do
        mkdir -p "$share/sysroot$(dirname "$lib")"
        cp -L "$lib" "$share/sysroot$lib" || fail "cannot copy $lib for the guest"
    done
fi
# Debug info makes it many times larger; 9p reads it slowly in the guest.
strip -o "$share/socketcan-test" "$bin" 2>/dev/null || cp "$bin" "$share/socketcan-test"
cp "$repo/config/uhp.dbc" "$share/uhp.dbc"

cat > "$share/guest.sh" <<'GUEST'
set -eu
manifest_dir="$1"; tmp_dir="$2"
if [ -d /mnt/share/sysroot ]; then cp -r /mnt/share/sysroot/. /; fi
# The daemon's 16 MiB receive buffer is capped at rmem_max.
sysctl -qw net.core.rmem_max=16777216
# The paths the binary was compiled with: the DBC at
# CARGO_MANIFEST_DIR/../../config/uhp.dbc, scratch under CARGO_TARGET_TMPDIR.
mkdir -p "$manifest_dir" "$manifest_dir/../../config" "$tmp_dir"
cp /mnt/share/uhp.dbc "$manifest_dir/../../config/uhp.dbc"
cp /mnt/share/socketcan-test /tmp/socketcan-test
rc=0
UHP_TEST_CAN_IFACE=vcan0 /tmp/socketcan-test --include-ignored --test-threads=1 > /tmp/test.out 2>&1 || rc=$?
cp /tmp/test.out /mnt/share/test.out
cat /tmp/test.out
exit "$rc"
GUEST

log "booting the guest"
rc=0
"$repo/tools/vm/run-guest.sh" --share "$share" --timeout "${UHP_VM_TIMEOUT:-300}" -- \
    sh guest.sh "$manifest_dir" "$target_dir/tmp" || rc=$?
[[ $rc == 0 ]] || { log "FAIL: the test in the guest failed (exit $rc)"; exit "$rc"; }

out="$share/test.out"
[[ -f "$out" ]] || fail "no test output came back from the guest"
grep -q "^test $real_bus_test \.\.\. ok$" "$out" || fail "the real-bus test did not run and pass in the guest"
summary="$(grep -E '^test result: ' "$out" | tail -n1)"
[[ "$summary" =~ ^test\ result:\ ok\.\ ([0-9]+)\ passed\;\ 0\ failed\;\ 0\ ignored ]] \
    || fail "not every test ran and passed: $summary"
log "PASS: ${BASH_REMATCH[1]} tests of tests/socketcan.rs on vcan0 in the guest, the real-bus one included"
