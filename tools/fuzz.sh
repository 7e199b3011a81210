#!/bin/sh
# Bounded cargo-fuzz run of every uhp-daemon fuzz target (docs/reliability.md):
# FUZZ_SECONDS each (default 30). Needs the nightly toolchain and cargo-fuzz
# (installed here if missing: `cargo install cargo-fuzz --locked`). New inputs
# go to a scratch corpus, the committed seeds in crates/uhp-daemon/fuzz/corpus
# stay as they are; crashes land in crates/uhp-daemon/fuzz/artifacts/TARGET.
set -eu
cd "$(dirname "$0")/../crates/uhp-daemon/fuzz"
SECS="${FUZZ_SECONDS:-30}"
export CARGO_TARGET_DIR="${CARGO_TARGET_DIR:-$PWD/target}"
command -v cargo-fuzz >/dev/null 2>&1 || cargo install cargo-fuzz --locked
scratch="${FUZZ_SCRATCH:-$(mktemp -d)}"
status=0
for t in frame_dbc candump mcap_replay config; do
  mkdir -p "$scratch/$t"
  echo "fuzz: $t for ${SECS} s"
  if ! cargo +nightly fuzz run "$t" "$scratch/$t" "corpus/$t" -- \
      -max_total_time="$SECS" -max_len=65536 -rss_limit_mb=2048 -print_final_stats=1; then
    echo "fuzz: $t FAILED (see artifacts/$t)"
    status=1
  fi
done
exit $status
