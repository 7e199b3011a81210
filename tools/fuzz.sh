#!/bin/sh
# Bounded cargo-fuzz run of every uhp-daemon fuzz target (docs/reliability.md).
#   FUZZ_SECONDS  per target (default 30)
#   FUZZ_BUILD    release: optimised, AddressSanitizer, 16 codegen units (the
#                 campaign; default) | dev: unoptimised, no sanitizer (the
#                 cheap cold build of the test command, tools/test-all.sh)
# Needs the nightly toolchain and cargo-fuzz (installed here if missing).
# New inputs go to a scratch corpus, the committed seeds in
# crates/uhp-daemon/fuzz/corpus stay as they are; a crash lands in
# crates/uhp-daemon/fuzz/artifacts/TARGET and makes the exit status 1.
# Exit status 2: fuzzing could not run here (the reason is printed).
set -eu
cd "$(dirname "$0")/../crates/uhp-daemon/fuzz"
SECS="${FUZZ_SECONDS:-30}"
BUILD="${FUZZ_BUILD:-release}"
export CARGO_TARGET_DIR="${CARGO_TARGET_DIR:-$PWD/target}"
if ! cargo +nightly --version >/dev/null 2>&1; then
  echo "fuzz: SKIPPED: no nightly toolchain (rustup toolchain install nightly)"
  exit 2
fi
if ! command -v cargo-fuzz >/dev/null 2>&1; then
  echo "fuzz: installing cargo-fuzz"
  cargo install cargo-fuzz --locked || { echo "fuzz: SKIPPED: cargo install cargo-fuzz failed"; exit 2; }
fi
case "$BUILD" in
  release) flags="-O --codegen-units 16" ;;
  dev) flags="--dev -s none" ;;
  *) echo "fuzz: FUZZ_BUILD must be release or dev"; exit 2 ;;
esac
scratch="${FUZZ_SCRATCH:-$(mktemp -d)}"
t0=$(date +%s)
# shellcheck disable=SC2086
cargo +nightly fuzz build $flags
echo "fuzz: build ($BUILD) $(( $(date +%s) - t0 )) s"
status=0
for t in frame_dbc candump mcap_replay config replay; do
  mkdir -p "$scratch/$t"
  echo "fuzz: $t for ${SECS} s"
  # shellcheck disable=SC2086
  if cargo +nightly fuzz run $flags "$t" "$scratch/$t" "corpus/$t" -- \
      -max_total_time="$SECS" -max_len=65536 -rss_limit_mb=2048 -print_final_stats=1 \
      >"$scratch/$t.log" 2>&1; then
    echo "fuzz: $t ok, $(grep -o 'number_of_executed_units: [0-9]*' "$scratch/$t.log" | grep -o '[0-9]*$') execs"
  else
    grep -E "panicked|ERROR|SUMMARY|Test unit written" "$scratch/$t.log" | head -8
    echo "fuzz: $t FAILED (input in artifacts/$t; log $scratch/$t.log)"
    status=1
  fi
done
echo "fuzz: total $(( $(date +%s) - t0 )) s"
exit $status
